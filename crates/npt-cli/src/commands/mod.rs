pub mod batch;
pub mod bench;
pub mod eval;
pub mod info;
pub mod kit;
pub mod transfer;

/// `npt adapters`: every adapter wgpu sees, best first.
pub fn adapters() -> anyhow::Result<()> {
    let list = npt_gpu::list_adapters();
    if list.is_empty() {
        println!("no GPU adapters found (install mesa-vulkan-drivers for lavapipe)");
    }
    for (i, a) in list.iter().enumerate() {
        let info = a.get_info();
        let soft = if npt_gpu::is_software(&info) {
            "  [software]"
        } else {
            ""
        };
        println!("{i}: {}{soft}", npt_gpu::describe(&info));
    }
    Ok(())
}
