//! The f64 reference behind the `Backend` trait passes the checks every backend does: the network's
//! invariances (identity order, max-pool pose order) hold in the oracle itself, and the shared
//! harness is exercised on the one backend it cannot disagree with by rounding.

use npt_core::reference::CpuReference;
use npt_core::{Backend, Network};

fn make(net: &Network, seed: u64) -> Box<dyn Backend> {
    Box::new(CpuReference {
        network: net.clone(),
        seed,
    })
}

npt_core::backend_parity_tests!(make);
