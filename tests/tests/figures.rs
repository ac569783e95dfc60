//! The `swarm figures` program, end to end: what it writes, and that a seed fixes it.

use std::process::Output;

use anyhow::Context;
use swarm_tests::{Scratch, program};

fn figures(args: &[&str]) -> anyhow::Result<Output> {
    let out = program("swarm")?
        .arg("figures")
        .args(args)
        .output()
        .context("running swarm figures")?;
    Ok(out)
}

#[test]
fn writes_every_figure_as_png_svg_and_csv() -> anyhow::Result<()> {
    let dir = Scratch::new("figures")?;
    let out = figures(&["--out", dir.path().to_str().context("utf-8 path")?])?;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for stem in ["fig2_probability", "fig3_gains", "fig4_heading"] {
        for ext in ["png", "svg", "csv"] {
            let f = dir.path().join(format!("{stem}.{ext}"));
            let len = std::fs::metadata(&f)
                .with_context(|| format!("{}", f.display()))?
                .len();
            assert!(len > 1000, "{} is only {len} bytes", f.display());
        }
        let png = std::fs::read(dir.path().join(format!("{stem}.png")))?;
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png is a PNG");
        let svg = std::fs::read_to_string(dir.path().join(format!("{stem}.svg")))?;
        assert!(
            svg.contains("<svg") && svg.contains("<text"),
            "{stem}.svg has text"
        );
    }
    let fig2 = std::fs::read_to_string(dir.path().join("fig2_probability.csv"))?;
    assert!(fig2.starts_with("trial,p_sl,p_rsp\n"));
    assert_eq!(fig2.lines().count(), 151);
    let fig3 = std::fs::read_to_string(dir.path().join("fig3_gains.csv"))?;
    assert!(fig3.starts_with("visit,series,kp,kd\n"));
    for series in ["robot1", "robot2", "robot3", "group"] {
        assert!(fig3.contains(&format!("40,{series},")), "{series} in fig3");
    }
    let fig4 = std::fs::read_to_string(dir.path().join("fig4_heading.csv"))?;
    assert!(fig4.starts_with("visit,t,theta\n"));
    for visit in ["1", "10", "20", "30"] {
        assert!(
            fig4.lines().any(|l| l.starts_with(&format!("{visit},"))),
            "visit {visit}"
        );
    }
    Ok(())
}

#[test]
fn the_same_seed_writes_the_same_data_byte_for_byte() -> anyhow::Result<()> {
    let (a, b, c) = (
        Scratch::new("seed-a")?,
        Scratch::new("seed-b")?,
        Scratch::new("seed-c")?,
    );
    for (dir, seed) in [(&a, "21"), (&b, "21"), (&c, "22")] {
        let out = figures(&[
            "--seed",
            seed,
            "--out",
            dir.path().to_str().context("utf-8 path")?,
        ])?;
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    for csv in ["fig2_probability.csv", "fig3_gains.csv", "fig4_heading.csv"] {
        let read = |d: &Scratch| std::fs::read(d.path().join(csv));
        assert_eq!(read(&a)?, read(&b)?, "{csv} differs for one seed");
        assert_ne!(read(&a)?, read(&c)?, "{csv} is the same for two seeds");
    }
    Ok(())
}

#[test]
fn a_bad_configuration_is_one_clear_line_and_writes_nothing() -> anyhow::Result<()> {
    let dir = Scratch::new("badcfg")?;
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[gains]\nkp0 = 0.05\nkd0 = 0.01\n")?;
    let out_dir = dir.path().join("out");
    let out = figures(&[
        "--config",
        cfg.to_str().context("utf-8 path")?,
        "--out",
        out_dir.to_str().context("utf-8 path")?,
    ])?;
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("gains.kp0 = 0.05 must exceed plant.spring (k) = 0.1"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!out_dir.exists());
    Ok(())
}

#[test]
fn a_short_run_draws_the_visits_it_has_and_says_which_it_leaves_out() -> anyhow::Result<()> {
    let scratch = Scratch::new("short-figures")?;
    let run = scratch.path().join("run");
    let launched = program("swarm")?
        .args([
            "launch",
            "--quiet",
            "--duration",
            "60",
            "--no-flight-record",
            "--out",
        ])
        .arg(&run)
        .output()?;
    assert!(
        launched.status.success(),
        "{}",
        String::from_utf8_lossy(&launched.stderr)
    );
    let out = scratch.path().join("figures");
    let drawn = figures(&[
        "--from-run",
        &run.to_string_lossy(),
        "--out",
        &out.to_string_lossy(),
    ])?;
    let said = String::from_utf8_lossy(&drawn.stdout);
    assert!(
        drawn.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&drawn.stderr)
    );
    assert!(said.contains("visits each)"), "{said}");
    assert!(
        said.contains("so Fig. 4 leaves out visits"),
        "a minute gives fewer than 30: {said}"
    );
    let csv = std::fs::read_to_string(out.join("run_fig4_heading.csv"))?;
    assert!(
        csv.lines().count() > 10,
        "the visits it has are drawn: {csv}"
    );
    Ok(())
}
