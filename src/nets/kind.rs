//! The actor networks smode knows, as a type (`--net`, `net:` in a scenario).

use crate::kind::Kind;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NetKind {
    Mlp,
    /// LipsNet-L (Song et al., ICML 2023): MLP controller scaled by a learned Lipschitz bound.
    LipsNet,
    /// LipsNet++ (Song et al., ICML 2025): a learned Fourier filter over an observation window,
    /// then an MLP controller.
    LipsNetPp,
    /// Liquid time-constant network (Hasani et al., AAAI 2021).
    Ltc,
    /// The paper's ODE-based smoothing network.
    Smode,
}

impl NetKind {
    /// Whether the network carries an ODE state from step to step (the one the filter
    /// diagnostics and the stateless evaluation are about).
    pub fn has_ode_state(self) -> bool {
        match self {
            NetKind::Ltc | NetKind::Smode => true,
            // LipsNet++'s state is its observation window, a delay line.
            NetKind::Mlp | NetKind::LipsNet | NetKind::LipsNetPp => false,
        }
    }
}

impl Kind for NetKind {
    const WHAT: &'static str = "net";

    fn all() -> &'static [NetKind] {
        // No wildcard: a new variant fails to compile here until it is listed below too.
        match NetKind::Mlp {
            NetKind::Mlp | NetKind::LipsNet | NetKind::Ltc | NetKind::Smode => {}
            NetKind::LipsNetPp => {}
        }
        &[
            NetKind::Mlp,
            NetKind::LipsNet,
            NetKind::LipsNetPp,
            NetKind::Ltc,
            NetKind::Smode,
        ]
    }

    fn name(self) -> &'static str {
        match self {
            NetKind::Mlp => "mlp",
            NetKind::LipsNet => "lipsnet",
            NetKind::LipsNetPp => "lipsnet-pp",
            NetKind::Ltc => "ltc",
            NetKind::Smode => "smode",
        }
    }

    fn aliases(self) -> &'static [&'static str] {
        match self {
            NetKind::LipsNet => &["lipsnet-l"],
            NetKind::LipsNetPp => &["lipsnet++", "lipsnet2"],
            NetKind::Mlp | NetKind::Ltc | NetKind::Smode => &[],
        }
    }
}

crate::impl_kind!(NetKind);
