//! `pns`: see `pns --help`.

use clap::Parser;

fn main() {
    let cli = pns::cli::Cli::parse();
    // An evaluation runs hundreds of walks: their stages' progress is noise.
    pns::init_logging(matches!(cli.command, pns::cli::Command::Eval(_)));
    // Reads FAILPOINTS (fault injection for tests); nothing set, nothing happens.
    let _faults = fail::FailScenario::setup();
    let who = match &cli.command {
        pns::cli::Command::Service(s) => format!("pns service {}", s.name.as_str()),
        _ => "pns".to_owned(),
    };
    let code = match pns::execute(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{who}: {e}");
            2
        }
    };
    std::process::exit(code);
}
