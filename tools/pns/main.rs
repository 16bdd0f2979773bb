//! `pns`: see `pns --help`.

use clap::Parser;

fn main() {
    pns::init_logging();
    let cli = pns::cli::Cli::parse();
    let code = match pns::execute(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("pns: {e}");
            2
        }
    };
    std::process::exit(code);
}
