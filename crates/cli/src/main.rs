//! The `topomap` command line (skeleton; helper C fills it in).
mod demo;
fn main() {
    let _ = demo::run;
}
