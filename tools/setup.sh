#!/usr/bin/env bash
# Provision the MuJoCo 3.17.0 runtime and Gymnasium 1.4.0's model files inside the project
# (third_party/, ignored by git). Idempotent: a second run only checks what is there.
# mujoco-rs 7 binds exactly MuJoCo 3.17.0 and panics at model load on any other version, so the
# version is pinned here, not left to whatever pip would pick.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="$root/third_party/mujoco"
lib="$dest/lib"
assets="$dest/assets"
stamp="$dest/.ready-3.17.0-gym-1.4.0"

if [ -f "$stamp" ] && [ -e "$lib/libmujoco.so" ] && [ -f "$assets/walker2d_v5.xml" ]; then
  exit 0
fi

py=""
for cand in python3 python; do
  if command -v "$cand" >/dev/null 2>&1 && "$cand" -m pip --version >/dev/null 2>&1; then py="$cand"; break; fi
done
if [ -z "$py" ]; then
  echo "smode setup: python3 with pip is needed to fetch the MuJoCo 3.17.0 wheel; install it (e.g. 'apt-get install python3-pip') and rerun tools/setup.sh" >&2
  exit 1
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
if ! "$py" -m pip download --quiet --no-deps --only-binary=:all: -d "$work" mujoco==3.17.0 gymnasium==1.4.0 >"$work/pip.log" 2>&1; then
  echo "smode setup: pip could not fetch mujoco==3.17.0 / gymnasium==1.4.0 (see below); check that PyPI is reachable and rerun tools/setup.sh" >&2
  tail -n 5 "$work/pip.log" >&2
  exit 1
fi

mkdir -p "$lib" "$assets"
"$py" - "$work" "$lib" "$assets" <<'PY'
import glob, os, sys, zipfile
work, lib, assets = sys.argv[1:4]
mj = glob.glob(os.path.join(work, "mujoco-3.17.0-*.whl"))
gy = glob.glob(os.path.join(work, "gymnasium-1.4.0-*.whl"))
if not mj or not gy:
    sys.exit("smode setup: downloaded wheels not found in " + work)
with zipfile.ZipFile(mj[0]) as z:
    data = z.read("mujoco/libmujoco.so.3.17.0")
    tmp = os.path.join(lib, "libmujoco.so.3.17.0.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, os.path.join(lib, "libmujoco.so.3.17.0"))
with zipfile.ZipFile(gy[0]) as z:
    prefix = "gymnasium/envs/mujoco/assets/"
    n = 0
    for name in z.namelist():
        if name.startswith(prefix) and not name.endswith("/"):
            out = os.path.join(assets, name[len(prefix):])
            os.makedirs(os.path.dirname(out), exist_ok=True)
            with open(out, "wb") as f:
                f.write(z.read(name))
            n += 1
    if n == 0:
        sys.exit("smode setup: no MuJoCo assets in the gymnasium wheel")
PY
ln -sf libmujoco.so.3.17.0 "$lib/libmujoco.so"
touch "$stamp"
echo "smode setup: MuJoCo 3.17.0 runtime and Gymnasium 1.4.0 assets ready in third_party/mujoco" >&2
