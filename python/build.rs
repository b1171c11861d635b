//! The extension links the libtorch of a torch wheel. Its rpath looks first beside the installed
//! package (`site-packages/torch/lib`, where `pip install torch==2.13.0` puts it: the wheel is
//! relocatable), then at the build's own `.venv` torch (the editable install of `make python`),
//! so `import articulate` needs no LD_LIBRARY_PATH either way.
fn main() {
    println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/../torch/lib");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
