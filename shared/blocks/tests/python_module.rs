//! The shipped `tools/python/knead_blocks.py` is exactly what `knead blocks python` generates.

#[test]
fn shipped_python_module_is_up_to_date() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tools/python/knead_blocks.py"
    );
    let shipped = std::fs::read_to_string(path).expect("tools/python/knead_blocks.py exists");
    let generated = knead_blocks::python::ctypes_module();
    assert!(
        shipped == generated,
        "tools/python/knead_blocks.py is stale: regenerate with \
         `cargo run -p knead -- blocks python > tools/python/knead_blocks.py`"
    );
}
