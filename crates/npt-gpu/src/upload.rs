//! Network parameters uploaded once per engine.

use npt_core::network::{Conv, Network, Spadain};
use wgpu::util::DeviceExt;

/// One convolution's buffer: `[out, in]` weights followed by `[out]` biases.
pub struct GpuConv {
    pub inp: usize,
    pub out: usize,
    pub buffer: wgpu::Buffer,
}

pub struct GpuBlock {
    /// SPAdaIN modulation tables `[C, 8]`: gamma weights xyz, gamma bias, beta weights xyz, beta bias.
    pub spadain1: wgpu::Buffer,
    pub spadain2: wgpu::Buffer,
    pub spadain_res: wgpu::Buffer,
    pub conv1: GpuConv,
    pub conv2: GpuConv,
    pub conv_res: GpuConv,
}

pub struct GpuNetwork {
    pub encoder: [GpuConv; 3],
    pub decoder: [GpuConv; 4],
    pub blocks: [GpuBlock; 3],
}

fn storage(device: &wgpu::Device, label: &str, data: &[f32]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(data),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

pub(crate) fn conv(device: &wgpu::Device, c: &Conv) -> GpuConv {
    let mut data = c.weight.clone();
    data.extend_from_slice(&c.bias);
    GpuConv {
        inp: c.inp,
        out: c.out,
        buffer: storage(device, "conv", &data),
    }
}

fn modulation(device: &wgpu::Device, s: &Spadain) -> wgpu::Buffer {
    let c = s.gamma.out;
    let mut t = Vec::with_capacity(c * 8);
    for o in 0..c {
        t.extend_from_slice(&s.gamma.weight[o * 3..o * 3 + 3]);
        t.push(s.gamma.bias[o]);
        t.extend_from_slice(&s.beta.weight[o * 3..o * 3 + 3]);
        t.push(s.beta.bias[o]);
    }
    storage(device, "spadain", &t)
}

impl GpuNetwork {
    pub fn upload(device: &wgpu::Device, net: &Network) -> Self {
        let block = |k: usize| {
            let b = &net.blocks[k];
            GpuBlock {
                spadain1: modulation(device, &b.spadain1),
                spadain2: modulation(device, &b.spadain2),
                spadain_res: modulation(device, &b.spadain_res),
                conv1: conv(device, &b.conv1),
                conv2: conv(device, &b.conv2),
                conv_res: conv(device, &b.conv_res),
            }
        };
        Self {
            encoder: [0, 1, 2].map(|k| conv(device, &net.encoder[k])),
            decoder: [0, 1, 2, 3].map(|k| conv(device, &net.decoder[k])),
            blocks: [block(0), block(1), block(2)],
        }
    }
}
