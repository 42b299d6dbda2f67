//! The correspondence network (`corr-v1`, `corr-v2`) behind the same backend choice as NPT: `auto` prefers a
//! real GPU (falling back to the native CPU engine when it fails mid-job) and takes the CPU engine on
//! machines whose only adapter is a software one; `gpu`, `cpu` and `reference` name one engine.

use crate::backend::BackendKind;
use crate::error::RuntimeError;
use crate::fallback::{CorrFallbackToCpu, Notice};
use crate::weights::read_tensors;
use npt_core::corr::{CorrBackend, CorrNetwork, CorrReference, CorrWeights};
use npt_cpu::{CpuCorrEngine, CpuOptions};
use npt_gpu::{EngineOptions, GpuContext, GpuCorrEngine};
use std::path::Path;

/// Loads a correspondence network's weights file, or the embedded copy `path` names
/// (`embedded:npt-corr.safetensors`, what [`crate::resolve_corr_weights`] gives when none is
/// named); an NPT file is an error that says so ([`npt_core::WeightsError::WrongNetwork`]), with
/// the path.
pub fn load_corr_weights(path: &Path) -> Result<CorrWeights, RuntimeError> {
    read_tensors(path)
        .and_then(CorrWeights::from_file)
        .map_err(|source| RuntimeError::Weights {
            path: path.to_path_buf(),
            source,
        })
}

/// `gpu` with the native CPU engine of `network` behind it.
pub(crate) fn fallback(
    gpu: Box<dyn CorrBackend + Send>,
    network: &CorrNetwork,
    notice: Option<Notice>,
) -> CorrFallbackToCpu {
    let network = network.clone();
    CorrFallbackToCpu::with_cpu(gpu, Box::new(move || cpu(&network)), notice)
}

pub(crate) fn cpu(network: &CorrNetwork) -> Result<Box<dyn CorrBackend + Send>, RuntimeError> {
    Ok(Box::new(
        CpuCorrEngine::new(network, CpuOptions::default()).map_err(RuntimeError::Cpu)?,
    ))
}

/// Opens the engine `kind` for a correspondence network, as [`crate::open_backend`] does for NPT:
/// `adapter` forces a GPU adapter by a substring of its name (honoured by `auto` even when it is a
/// software one); with `auto`, a GPU that fails during a job hands it to the native CPU engine and
/// `on_fallback` hears about it once; `gpu` reports the failure as an error.
pub fn open_corr_backend(
    kind: BackendKind,
    adapter: Option<&str>,
    network: &CorrNetwork,
    on_fallback: Option<Notice>,
) -> Result<Box<dyn CorrBackend + Send>, RuntimeError> {
    let gpu = |ctx| GpuCorrEngine::new(ctx, network, EngineOptions::default());
    match kind {
        BackendKind::Reference => Ok(Box::new(CorrReference::new(network.clone()))),
        BackendKind::Cpu => cpu(network),
        BackendKind::Gpu => {
            let ctx = GpuContext::new(adapter).map_err(RuntimeError::Gpu)?;
            Ok(Box::new(gpu(ctx).map_err(RuntimeError::Gpu)?))
        }
        BackendKind::Auto => match GpuContext::new(adapter) {
            Ok(ctx) if !ctx.is_software() || adapter.is_some() => {
                let engine = gpu(ctx).map_err(RuntimeError::Gpu)?;
                Ok(Box::new(fallback(Box::new(engine), network, on_fallback)))
            }
            _ => cpu(network),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use npt_core::resample::body_cloud as cloud;
    use npt_core::testing::corr_parity::awkward;
    use npt_core::BackendError;
    use std::sync::{Arc, Mutex};

    /// A device that fails on its second job, as a GPU that runs out of memory would.
    struct FailingGpu(usize);

    impl CorrBackend for FailingGpu {
        fn describe(&self) -> String {
            "gpu: test device".into()
        }
        fn canonical(&mut self, meshes: &[&[Vec3]]) -> Result<Vec<Vec<Vec3>>, BackendError> {
            npt_core::corr::check_meshes(meshes)?;
            self.0 += 1;
            if self.0 >= 2 {
                return Err(BackendError::Device("out of memory".into()));
            }
            Ok(meshes.iter().map(|m| m.to_vec()).collect())
        }
    }

    #[test]
    fn a_device_failure_moves_the_job_to_the_cpu_once() {
        let net = CorrNetwork::random(awkward(), 3);
        let said = Arc::new(Mutex::new(Vec::<String>::new()));
        let log = said.clone();
        let mut be = fallback(
            Box::new(FailingGpu(0)),
            &net,
            Some(Box::new(move |m: &str| log.lock().unwrap().push(m.into()))),
        );
        let mesh = cloud(40, 1);
        assert_eq!(
            be.canonical(&[&mesh]).unwrap()[0],
            mesh,
            "first job on the GPU"
        );
        let want = npt_core::corr::canonical_one(&net, &mesh);
        let got = be.canonical(&[&mesh]).expect("second job falls back");
        assert!(npt_core::testing::max_rel_err(&got[0], &want) < 1e-4);
        assert!(
            be.describe().contains("after a GPU failure: out of memory"),
            "{}",
            be.describe()
        );
        be.canonical(&[&mesh]).unwrap();
        let said = said.lock().unwrap();
        assert_eq!(said.len(), 1, "one notice: {said:?}");
        assert!(
            said[0].contains("gpu: test device failed (out of memory)"),
            "{}",
            said[0]
        );
    }

    #[test]
    fn input_errors_do_not_fall_back() {
        let net = CorrNetwork::random(awkward(), 3);
        let mut be = fallback(Box::new(FailingGpu(0)), &net, None);
        let tiny = cloud(3, 1);
        assert!(matches!(
            be.canonical(&[&tiny]),
            Err(BackendError::Input(_))
        ));
        assert!(be.describe().starts_with("gpu"), "still on the GPU");
    }
}
