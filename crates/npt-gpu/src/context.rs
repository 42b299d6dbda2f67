//! Adapter choice and device creation.

use crate::error::GpuError;
use std::sync::{Arc, Mutex};

/// An open device with what we learnt about its adapter.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub timestamps: bool,
    /// A device-lost report or an error no scope caught. wgpu's default for these is a panic;
    /// here they are recorded and returned by the next [`GpuContext::checked`] call instead.
    fault: Arc<Mutex<Option<String>>>,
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
        let fault: Arc<Mutex<Option<String>>> = Arc::default();
        let record = |fault: &Arc<Mutex<Option<String>>>, message: String| {
            if let Ok(mut f) = fault.lock() {
                f.get_or_insert(message);
            }
        };
        let f = fault.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| record(&f, e.to_string())));
        let f = fault.clone();
        device.set_device_lost_callback(move |reason, message| {
            record(&f, format!("device lost ({reason:?}): {message}"))
        });
        Ok(Self {
            device,
            queue,
            info,
            limits,
            timestamps,
            fault,
        })
    }

    /// Runs `f` (allocations, dispatches) under out-of-memory, validation and internal error
    /// scopes and waits for the device: any error becomes a [`GpuError::Failed`] naming the adapter
    /// instead of a panic, and so does a device lost earlier.
    pub fn checked<T>(&self, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        self.take_fault()?;
        let scopes = [
            wgpu::ErrorFilter::OutOfMemory,
            wgpu::ErrorFilter::Validation,
            wgpu::ErrorFilter::Internal,
        ]
        .map(|filter| self.device.push_error_scope(filter));
        let out = f();
        // Innermost scope first, as wgpu requires.
        let mut first = None;
        for scope in scopes.into_iter().rev() {
            if let Some(e) = pollster::block_on(scope.pop()) {
                first.get_or_insert(e.to_string());
            }
        }
        if let Some(message) = first {
            return Err(self.failed(message));
        }
        self.take_fault()?;
        Ok(out)
    }

    fn take_fault(&self) -> Result<(), GpuError> {
        let fault = self.fault.lock().ok().and_then(|mut f| f.take());
        match fault {
            Some(message) => Err(self.failed(message)),
            None => Ok(()),
        }
    }

    fn failed(&self, message: String) -> GpuError {
        GpuError::Failed {
            adapter: self.describe(),
            message,
        }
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
