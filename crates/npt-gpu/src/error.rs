#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found{0}. For a software adapter install Mesa's lavapipe \
         (Debian/Ubuntu: apt-get install mesa-vulkan-drivers libvulkan1)"
    )]
    NoAdapter(String),
    #[error("no adapter matches {wanted:?}; available: {available}")]
    AdapterNotFound { wanted: String, available: String },
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("GPU readback failed: {0}")]
    Readback(String),
    #[error("{0}")]
    TooLarge(String),
    /// A network whose parameters do not match its config.
    #[error("network parameters do not match its config: {0}")]
    Network(String),
    /// Out of memory, a validation error or a lost device, caught by an error scope.
    #[error("GPU error on {adapter}: {message}")]
    Failed { adapter: String, message: String },
}

impl From<GpuError> for npt_core::BackendError {
    fn from(e: GpuError) -> Self {
        npt_core::BackendError::Device(e.to_string())
    }
}
