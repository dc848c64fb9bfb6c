//! `vgyro eval`: the accuracy benchmark on the simulated board (known truth). Runs every
//! scenario file (default: all of `config/eval/*.toml`) through [`vgyro::eval`], prints
//! and optionally writes the markdown tables (`--markdown`), the JSON results (`--json`)
//! and the plots (`--plots DIR`, PNG and SVG; feature `plots`), and reproduces the seed paper's
//! 35 -> 1.07 deg/h claim on the scenario named `seed_rho05`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use vgyro::eval::{claim, report, run_scenario, EvalOptions, Scenario};

/// Arguments of `vgyro eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario files (full vgyro configs with [board], [simulator], [fusion]); default:
    /// every `*.toml` in `--dir`.
    #[arg(long = "config")]
    pub configs: Vec<PathBuf>,
    /// Directory of scenario files.
    #[arg(long, default_value = "config/eval")]
    pub dir: PathBuf,
    /// Short runs (smoke test; the figures are then rough).
    #[arg(long)]
    pub quick: bool,
    /// Write the markdown tables here.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the plots (PNG and SVG) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Skip the seed-claim reproduction.
    #[arg(long)]
    pub no_claim: bool,
}

fn scenario_files(args: &Args) -> anyhow::Result<Vec<PathBuf>> {
    if !args.configs.is_empty() {
        return Ok(args.configs.clone());
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(&args.dir)
        .with_context(|| format!("reading scenario directory {}", args.dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    anyhow::ensure!(!v.is_empty(), "no scenario files in {}", args.dir.display());
    Ok(v)
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    super::cli::check_plots_built("--plots", args.plots.as_deref())?;
    let opts = if args.quick {
        EvalOptions::quick()
    } else {
        EvalOptions::full()
    };
    let files = scenario_files(&args)?;
    let mut results = Vec::new();
    let mut md = String::from("## Scenarios\n\n");
    let mut seed_claim = None;
    for f in &files {
        let sc = Scenario::load(f)?;
        let t = Instant::now();
        let r = run_scenario(&sc, &opts)?;
        eprintln!(
            "eval: {} done in {:.1} s",
            r.name,
            t.elapsed().as_secs_f64()
        );
        md.push_str(&report::markdown(&r));
        if sc.name == "seed_rho05" && !args.no_claim {
            let t = Instant::now();
            let c = claim::reproduce(&sc, &opts, claim::SEED_TARGET_DEG_H)?;
            eprintln!(
                "eval: seed claim done in {:.1} s",
                t.elapsed().as_secs_f64()
            );
            seed_claim = Some(c);
        }
        results.push(r);
    }
    if let Some(c) = &seed_claim {
        md.push_str("## The seed's claim (35 -> 1.07 deg/h), on `seed_rho05`\n\n");
        md.push_str(&report::claim_markdown(c));
    }
    println!("{md}");
    if let Some(p) = &args.markdown {
        write(p, &md)?;
    }
    if let Some(p) = &args.json {
        let v = serde_json::json!({
            "options": opts,
            "scenarios": results,
            "seed_claim": seed_claim,
        });
        write(p, &serde_json::to_string_pretty(&v)?)?;
    }
    #[cfg(feature = "plots")]
    if let Some(dir) = &args.plots {
        vgyro::eval::plots::write_plots(&results, dir)?;
    }
    Ok(())
}
