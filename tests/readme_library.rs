//! The README's "Library" example is `examples/readme_library.rs`, verbatim: this test keeps
//! the two identical and runs the example.

#[path = "../examples/readme_library.rs"]
mod readme_library;

#[test]
fn the_readme_library_block_is_the_example_and_runs() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README");
    let library = &readme[readme.find("## Library").expect("a Library section")..];
    let start = library.find("```rust\n").expect("a rust block") + "```rust\n".len();
    let block = &library[start..start + library[start..].find("```\n").expect("closed")];
    let example =
        std::fs::read_to_string(root.join("examples/readme_library.rs")).expect("example");
    assert_eq!(
        block, example,
        "README block and examples/readme_library.rs differ"
    );
    readme_library::main().expect("the README example runs");
}
