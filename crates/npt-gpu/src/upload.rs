//! Network parameters uploaded once per engine.

use crate::plan::MAX_WINDOW_BYTES;
use npt_core::network::{Conv, Network, Spadain};
use wgpu::util::DeviceExt;

/// One convolution's buffer: `[out, in]` weights followed by `[out]` biases.
pub struct GpuConv {
    pub inp: usize,
    pub out: usize,
    pub buffer: wgpu::Buffer,
    /// For `shaders/matmul_rows.wgsl`: the weights again as uniform windows of [`ROWS`] output
    /// channels by at most [`WINDOW`] input channels, `[k][ROWS]` each, [`MAX_WINDOW_BYTES`] apart
    /// (row block-major). `None` when the engine runs the tiled kernel.
    pub rows: Option<wgpu::Buffer>,
}

/// Output channels of one `matmul_rows` dispatch (`ROWS` in the shader).
pub const ROWS: usize = 32;
/// Columns of one `matmul_rows` invocation (`COLS` in the shader).
pub const COLS: usize = 16;
/// Invocations of one `matmul_rows` workgroup (its `@workgroup_size`).
pub const GROUP: usize = 64;
/// Input channels of one weight window: `ROWS x WINDOW` floats fill [`MAX_WINDOW_BYTES`].
pub const WINDOW: usize = MAX_WINDOW_BYTES as usize / 4 / ROWS;
/// Floats of uniform slack after a table bound as a window (the shader declares 16 KiB windows of
/// statistics and modulation, which must lie inside the buffer).
pub const WINDOW_SLACK_FLOATS: usize = 4096;

impl GpuConv {
    /// Reduction windows of this convolution: `(k0, kw)`.
    pub fn windows(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.inp.div_ceil(WINDOW)).map(|i| (i * WINDOW, WINDOW.min(self.inp - i * WINDOW)))
    }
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
    upload(device, label, data, wgpu::BufferUsages::STORAGE)
}

fn upload(
    device: &wgpu::Device,
    label: &str,
    data: &[f32],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(data),
        usage,
    })
}

/// Uploads a convolution; `rows` adds the weight windows of `shaders/matmul_rows.wgsl`.
pub(crate) fn conv(device: &wgpu::Device, c: &Conv, rows: bool) -> GpuConv {
    let mut data = c.weight.clone();
    data.extend_from_slice(&c.bias);
    let window_floats = MAX_WINDOW_BYTES as usize / 4;
    let rows = rows.then(|| {
        let windows = c.inp.div_ceil(WINDOW);
        let mut t = vec![0f32; c.out.div_ceil(ROWS) * windows * window_floats];
        for o in 0..c.out {
            for k in 0..c.inp {
                let window = (o / ROWS) * windows + k / WINDOW;
                t[window * window_floats + (k % WINDOW) * ROWS + o % ROWS] =
                    c.weight[o * c.inp + k];
            }
        }
        upload(device, "conv rows", &t, wgpu::BufferUsages::UNIFORM)
    });
    GpuConv {
        inp: c.inp,
        out: c.out,
        buffer: storage(device, "conv", &data),
        rows,
    }
}

fn modulation(device: &wgpu::Device, s: &Spadain, rows: bool) -> wgpu::Buffer {
    let c = s.gamma.out;
    let mut t = Vec::with_capacity(c * 8);
    for o in 0..c {
        t.extend_from_slice(&s.gamma.weight[o * 3..o * 3 + 3]);
        t.push(s.gamma.bias[o]);
        t.extend_from_slice(&s.beta.weight[o * 3..o * 3 + 3]);
        t.push(s.beta.bias[o]);
    }
    if rows {
        // Bound as uniform windows by matmul_rows.
        t.resize(t.len() + WINDOW_SLACK_FLOATS, 0.0);
        upload(
            device,
            "spadain",
            &t,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::UNIFORM,
        )
    } else {
        storage(device, "spadain", &t)
    }
}

impl GpuNetwork {
    /// `rows`: also the layouts `shaders/matmul_rows.wgsl` reads.
    pub fn upload(device: &wgpu::Device, net: &Network, rows: bool) -> Self {
        let block = |k: usize| {
            let b = &net.blocks[k];
            GpuBlock {
                spadain1: modulation(device, &b.spadain1, rows),
                spadain2: modulation(device, &b.spadain2, rows),
                spadain_res: modulation(device, &b.spadain_res, rows),
                conv1: conv(device, &b.conv1, rows),
                conv2: conv(device, &b.conv2, rows),
                conv_res: conv(device, &b.conv_res, rows),
            }
        };
        Self {
            encoder: [0, 1, 2].map(|k| conv(device, &net.encoder[k], rows)),
            decoder: [0, 1, 2, 3].map(|k| conv(device, &net.decoder[k], rows)),
            blocks: [block(0), block(1), block(2)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_the_rows_shader() {
        let src = crate::shaders::MATMUL_ROWS;
        assert!(src.contains(&format!("const ROWS: u32 = {ROWS}u;")));
        assert!(src.contains(&format!("const COLS: u32 = {COLS}u;")));
        assert!(src.contains(&format!("@workgroup_size({GROUP})")));
    }
}
