pub mod batch;
pub mod bench;
pub mod eval;
mod eval_fit;
pub mod info;
pub mod kit;
pub mod transfer;

/// `npt adapters`: every adapter wgpu sees, best first.
pub fn adapters() -> anyhow::Result<()> {
    let list = npt_runtime::adapters();
    if list.is_empty() {
        println!("no GPU adapters found (install mesa-vulkan-drivers for lavapipe)");
    }
    for (i, a) in list.iter().enumerate() {
        let soft = if a.software { "  [software]" } else { "" };
        println!("{i}: {}{soft}", a.description);
    }
    Ok(())
}
