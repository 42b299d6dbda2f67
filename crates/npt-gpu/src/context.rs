//! Adapter choice and device creation.

use crate::error::GpuError;

/// An open device with what we learnt about its adapter.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub timestamps: bool,
}

/// Environment variable that forces an adapter (substring of its name, backend or type).
pub const ADAPTER_ENV: &str = "NPT_ADAPTER";

fn rank(info: &wgpu::AdapterInfo) -> u32 {
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// "name (backend, type)", as printed by the tools.
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?})",
        info.name.trim(),
        info.backend,
        info.device_type
    )
}

/// True for software rasterizers (llvmpipe/lavapipe, SwiftShader, WARP).
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let n = info.name.to_ascii_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || n.contains("llvmpipe")
        || n.contains("swiftshader")
        || n.contains("warp")
}

/// Every adapter wgpu can see, best first.
pub fn list_adapters() -> Vec<wgpu::Adapter> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    // GL is left out unless asked for (WGPU_BACKEND): its compute support is weaker and probing it is noisy.
    let backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
    let mut v = pollster::block_on(instance.enumerate_adapters(backends));
    // Prefer Vulkan/Metal/DX12 over GL for the same device: compute support is better there.
    v.sort_by_key(|a| {
        let i = a.get_info();
        (rank(&i), i.backend == wgpu::Backend::Gl)
    });
    v
}

impl GpuContext {
    /// Opens the best adapter, or the one `wanted` (else `$NPT_ADAPTER`) names.
    pub fn new(wanted: Option<&str>) -> Result<Self, GpuError> {
        let env = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.is_empty());
        let wanted = wanted.map(str::to_string).or(env);
        let adapters = list_adapters();
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter(String::new()));
        }
        let adapter = match &wanted {
            None => adapters.into_iter().next(),
            Some(w) => {
                let w = w.to_ascii_lowercase();
                let found = adapters.iter().position(|a| {
                    let i = a.get_info();
                    describe(&i).to_ascii_lowercase().contains(&w)
                        || (w == "software" && is_software(&i))
                });
                match found {
                    Some(k) => adapters.into_iter().nth(k),
                    None => {
                        let available = adapters
                            .iter()
                            .map(|a| describe(&a.get_info()))
                            .collect::<Vec<_>>()
                            .join("; ");
                        return Err(GpuError::AdapterNotFound {
                            wanted: w,
                            available,
                        });
                    }
                }
            }
        }
        .ok_or_else(|| GpuError::NoAdapter(String::new()))?;
        Self::from_adapter(&adapter)
    }

    pub fn from_adapter(adapter: &wgpu::Adapter) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        // Ask for everything the adapter offers: big meshes need its real buffer and binding limits.
        let limits = adapter.limits();
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut required_features = wgpu::Features::empty();
        if timestamps {
            required_features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("npt"),
            required_features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Self {
            device,
            queue,
            info,
            limits,
            timestamps,
        })
    }

    pub fn describe(&self) -> String {
        describe(&self.info)
    }

    pub fn is_software(&self) -> bool {
        is_software(&self.info)
    }

    /// Largest byte size one storage binding may have here.
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }
}
