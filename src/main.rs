//! The `gcpose` command line. A thin layer over the library: argument parsing, files and
//! printing live in [`cli`]; every figure comes from `gcpose` itself.

mod cli;

fn main() -> std::process::ExitCode {
    cli::run()
}
