//! The optimal finite-horizon cost of the LQR task (discrete Riccati recursion), used to report
//! how far a trained policy is from optimal. Unconstrained and undiscounted, as the TAR is.

use crate::envs::lqr::LqrConfig;

/// P_0 of the backward recursion over `horizon` steps: the optimal cost from x is xᵀ P_0 x.
pub fn finite_horizon_p(cfg: &LqrConfig, horizon: usize) -> [[f64; 2]; 2] {
    let dt = cfg.dt;
    let a = [[1.0, dt], [0.0, 1.0]];
    let b = [dt * dt, dt];
    let q = [[cfg.q[0], 0.0], [0.0, cfg.q[1]]];
    let mut p = [[0.0; 2]; 2];
    for _ in 0..horizon {
        // K = (R + Bᵀ P B)⁻¹ Bᵀ P A ;  P ← Q + Aᵀ P A − Aᵀ P B K
        let pb = [
            p[0][0] * b[0] + p[0][1] * b[1],
            p[1][0] * b[0] + p[1][1] * b[1],
        ];
        let s = cfg.r + b[0] * pb[0] + b[1] * pb[1];
        let bpa = [
            pb[0] * a[0][0] + pb[1] * a[1][0],
            pb[0] * a[0][1] + pb[1] * a[1][1],
        ];
        let k = [bpa[0] / s, bpa[1] / s];
        let mut pa = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                pa[i][j] = (0..2).map(|m| p[i][m] * a[m][j]).sum();
            }
        }
        let mut np = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                let apa: f64 = (0..2).map(|m| a[m][i] * pa[m][j]).sum();
                np[i][j] = q[i][j] + apa - bpa[i] * k[j];
            }
        }
        p = np;
    }
    p
}

/// Optimal undiscounted return (negative cost) from x0 over `horizon` steps.
pub fn optimal_return(cfg: &LqrConfig, x0: [f64; 2], horizon: usize) -> f64 {
    let p = finite_horizon_p(cfg, horizon);
    -(p[0][0] * x0[0] * x0[0] + 2.0 * p[0][1] * x0[0] * x0[1] + p[1][1] * x0[1] * x0[1])
}
