# The run directories under docs/results/smoothing are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smoothing docs/results/smoothing
# The policy output u_t behind the training-mode action filter, recovered from the applied
# action of `smode fluctuation` traces: a_0 = u_0, a_t = b*a_(t-1) + (1-b)*u_t (u clipped to
# [-1, 1]), so u_t = (a_t - b*a_(t-1))/(1-b). Prints the fluctuation ratio (eq. 5) of both.
import csv,sys,math,glob
def fl(acts):
    if len(acts)<2: return 0
    return sum(math.sqrt(sum((b-a)**2 for a,b in zip(x,y))) for x,y in zip(acts,acts[1:]))/(len(acts)-1)
# Run from a folder holding copies of the grid runs mlp-afilter{0.5,0.8}-noise0.2-s{0..4}, after
# `smode fluctuation --run <copy> --episodes 20` on each.
for b in (0.5,0.8):
  rows=[]
  for s in range(5):
    f=f'mlp-afilter{b}-noise0.2-s{s}/fluctuation/gaussian-0.2/trace.csv'
    r=list(csv.DictReader(open(f)))
    acols=[k for k in r[0] if k.startswith('action_')]
    eps={}
    for x in r: eps.setdefault(int(x['episode']),[]).append([float(x[k]) for k in acols])
    fa=[];fr=[]
    for e,A in eps.items():
        U=[A[0]]+[[(a-b*p)/(1-b) for a,p in zip(A[t],A[t-1])] for t in range(1,len(A))]
        fa.append(fl(A)); fr.append(fl(U))
    rows.append((s,sum(fa)/len(fa),sum(fr)/len(fr)))
    print(b,s,'applied %.4f raw %.4f'%rows[-1][1:])
  print(b,'mean applied %.4f raw %.4f'%(sum(x[1] for x in rows)/5,sum(x[2] for x in rows)/5))
