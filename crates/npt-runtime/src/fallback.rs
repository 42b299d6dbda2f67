//! `auto` on a real GPU: when the device fails mid-job (out of memory, a lost device, a validation
//! error), the job goes on on the native CPU engine instead of stopping. One implementation for
//! both networks ([`Backend`] for pose transfer, [`CorrBackend`] for correspondence).

use crate::error::RuntimeError;
use npt_core::corr::CorrBackend;
use npt_core::{Backend, BackendError};

/// Called once, with a sentence for the user, when a job moves to the CPU.
pub type Notice = Box<dyn Fn(&str) + Send>;

/// An engine that can say what it is (both network traits can).
pub trait Engine {
    fn describe(&self) -> String;
}

impl Engine for dyn Backend + Send {
    fn describe(&self) -> String {
        Backend::describe(self)
    }
}

impl Engine for dyn CorrBackend + Send {
    fn describe(&self) -> String {
        CorrBackend::describe(self)
    }
}

/// Opens the CPU engine when the GPU is left.
pub type OpenCpu<E> = Box<dyn Fn() -> Result<Box<E>, RuntimeError> + Send>;

/// A GPU engine that hands its job, and every later one, to the CPU engine on a device failure;
/// input errors are returned as they are (bad input fails the same way everywhere).
pub struct Fallback<E: ?Sized + Engine> {
    gpu: Option<Box<E>>,
    cpu: Option<Box<E>>,
    open_cpu: OpenCpu<E>,
    notice: Option<Notice>,
    /// Why the GPU was left (shown by `describe`).
    reason: Option<String>,
}

/// The pose-transfer network's fallback.
pub type FallbackToCpu = Fallback<dyn Backend + Send>;

/// The correspondence network's fallback.
pub type CorrFallbackToCpu = Fallback<dyn CorrBackend + Send>;

impl<E: ?Sized + Engine> Fallback<E> {
    /// `gpu`, handing over to the engine `open_cpu` opens on a device failure (`notice` is told).
    pub fn with_cpu(gpu: Box<E>, open_cpu: OpenCpu<E>, notice: Option<Notice>) -> Self {
        Self {
            gpu: Some(gpu),
            cpu: None,
            open_cpu,
            notice,
            reason: None,
        }
    }

    fn leave_gpu(&mut self, error: String) -> Result<(), BackendError> {
        let gpu = self.gpu.take().map(|g| g.describe()).unwrap_or_default();
        let cpu = (self.open_cpu)().map_err(|e| {
            BackendError::Device(format!("{error}; the CPU fallback failed too: {e}"))
        })?;
        let message = format!("{gpu} failed ({error}); continuing on {}", cpu.describe());
        if let Some(n) = &self.notice {
            n(&message);
        }
        self.reason = Some(error);
        self.cpu = Some(cpu);
        Ok(())
    }

    fn describe_engine(&self) -> String {
        match (&self.gpu, &self.cpu, &self.reason) {
            (Some(g), _, _) => g.describe(),
            (None, Some(c), Some(r)) => format!("{} (after a GPU failure: {r})", c.describe()),
            (None, Some(c), None) => c.describe(),
            (None, None, _) => "no backend".into(),
        }
    }

    /// Runs `job` on the GPU, or on the CPU once a device failure has moved the work there.
    fn run<T>(
        &mut self,
        mut job: impl FnMut(&mut E) -> Result<T, BackendError>,
    ) -> Result<T, BackendError> {
        if let Some(gpu) = &mut self.gpu {
            match job(gpu) {
                Err(BackendError::Device(e)) => self.leave_gpu(e)?,
                other => return other,
            }
        }
        match &mut self.cpu {
            Some(cpu) => job(cpu),
            None => Err(BackendError::Device("no backend is open".into())),
        }
    }

    /// The engine that runs now.
    fn current(&mut self) -> Option<&mut E> {
        match (&mut self.gpu, &mut self.cpu) {
            (Some(b), _) | (None, Some(b)) => Some(b),
            (None, None) => None,
        }
    }
}

impl Backend for FallbackToCpu {
    fn describe(&self) -> String {
        self.describe_engine()
    }

    fn forward(
        &mut self,
        identity: &[glam::Vec3],
        poses: &[&[glam::Vec3]],
    ) -> Result<Vec<Vec<glam::Vec3>>, BackendError> {
        self.run(|b| b.forward(identity, poses))
    }

    fn kernel_profile(
        &mut self,
        identity: &[glam::Vec3],
        poses: &[&[glam::Vec3]],
    ) -> Result<Option<Vec<(&'static str, f64)>>, BackendError> {
        match self.current() {
            Some(b) => b.kernel_profile(identity, poses),
            None => Ok(None),
        }
    }
}

impl CorrBackend for CorrFallbackToCpu {
    fn describe(&self) -> String {
        self.describe_engine()
    }

    fn canonical(
        &mut self,
        meshes: &[&[glam::Vec3]],
    ) -> Result<Vec<Vec<glam::Vec3>>, BackendError> {
        self.run(|b| b.canonical(meshes))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npt_core::resample::body_cloud as cloud;
    use npt_core::testing::parity::awkward;
    use npt_core::Network;
    use npt_core::Variant;
    use std::sync::{Arc, Mutex};

    /// A device that fails on its second job, as a GPU that runs out of memory would.
    struct FailingGpu(usize);

    impl Backend for FailingGpu {
        fn describe(&self) -> String {
            "gpu: test device".into()
        }
        fn forward(
            &mut self,
            identity: &[glam::Vec3],
            poses: &[&[glam::Vec3]],
        ) -> Result<Vec<Vec<glam::Vec3>>, BackendError> {
            self.0 += 1;
            if identity.len() < 4 {
                return Err(BackendError::Input("too few vertices".into()));
            }
            if self.0 >= 2 {
                return Err(BackendError::Device("out of memory".into()));
            }
            Ok(vec![identity.to_vec(); poses.len()])
        }
    }

    fn network() -> Network {
        Network::random(awkward(Variant::MaxPool), 3)
    }

    #[test]
    fn a_device_failure_moves_the_job_to_the_cpu_once() {
        let net = network();
        let said = Arc::new(Mutex::new(Vec::<String>::new()));
        let log = said.clone();
        let mut be = crate::backend::fallback(
            Box::new(FailingGpu(0)),
            &net,
            Some(Box::new(move |m: &str| log.lock().unwrap().push(m.into()))),
        );
        let (id, pose) = (cloud(40, 1), cloud(40, 2));
        assert_eq!(
            be.forward(&id, &[&pose]).unwrap()[0],
            id,
            "first job on the GPU"
        );
        let want = crate::backend::cpu(&net)
            .unwrap()
            .forward(&id, &[&pose])
            .unwrap();
        let got = be.forward(&id, &[&pose]).expect("second job falls back");
        assert!(npt_core::testing::max_abs_err(&got[0], &want[0]) < 1e-6);
        assert!(
            be.describe().contains("after a GPU failure: out of memory"),
            "{}",
            be.describe()
        );
        be.forward(&id, &[&pose]).unwrap();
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
        let net = network();
        let mut be = crate::backend::fallback(Box::new(FailingGpu(0)), &net, None);
        let tiny = cloud(3, 1);
        assert!(matches!(
            be.forward(&tiny, &[&tiny]),
            Err(BackendError::Input(_))
        ));
        assert!(be.describe().starts_with("gpu"), "still on the GPU");
    }
}
