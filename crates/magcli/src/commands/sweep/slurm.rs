//! The Slurm launcher of `magcli sweep`: the units that are not done become one job array.
//!
//! Into DIR/slurm/ go the plan of each submission (`plan-K.json`: the base job and the units,
//! by array task id), its sbatch script (`sweep-K.sbatch`), the task logs
//! (`logs/<job>_<task>.log`) and `submissions.json` (job id and units of each submission).
//! Each task runs `magcli sweep-unit --plan plan-K.json --unit $SLURM_ARRAY_TASK_ID` with the
//! absolute path of the submitting binary. While waiting, squeue and the unit results give
//! the tasks done / running / pending / failed. Run again, the sweep leaves the units of
//! tasks still queued or running to them and submits only what is missing or failed.
//! Slurm is the scheduler: nothing here queues or dispatches work itself.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use serde::{Deserialize, Serialize};

use super::Sweep;
use super::unit::{Plan, Unit};
use crate::cli::SlurmArgs;
use crate::exit::usage;
use crate::settings::SlurmFile;

/// Cluster options, resolved: flags over the TOML file's `[slurm]` table over defaults.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SlurmOptions {
    /// Array tasks at once (`%P`); `None` = as many as Slurm allows.
    pub max_parallel: Option<usize>,
    /// Submit and return.
    pub no_wait: bool,
    partition: Option<String>,
    time: Option<String>,
    account: Option<String>,
    cpus_per_task: usize,
    mem: Option<String>,
    extra: Vec<String>,
}

/// Fails when a Slurm option is given without `--launcher slurm`.
pub(super) fn reject_flags(a: &SlurmArgs) -> Result<()> {
    let given = a.max_parallel.is_some()
        || a.no_wait
        || a.partition.is_some()
        || a.time.is_some()
        || a.account.is_some()
        || a.cpus_per_task.is_some()
        || a.mem.is_some()
        || !a.sbatch_line.is_empty();
    if given {
        return Err(usage(
            "--max-parallel, --no-wait and the cluster options need --launcher slurm",
        ));
    }
    Ok(())
}

impl SlurmOptions {
    /// Resolves and checks the options.
    pub fn resolve(a: &SlurmArgs, file: Option<&SlurmFile>) -> Result<SlurmOptions> {
        let f = file.cloned().unwrap_or_default();
        let mut extra = f.extra.unwrap_or_default();
        extra.extend(a.sbatch_line.iter().cloned());
        let o = SlurmOptions {
            max_parallel: a.max_parallel.or(f.max_parallel),
            no_wait: a.no_wait,
            partition: a.partition.clone().or(f.partition),
            time: a.time.clone().or(f.time),
            account: a.account.clone().or(f.account),
            cpus_per_task: a.cpus_per_task.or(f.cpus_per_task).unwrap_or(1),
            mem: a.mem.clone().or(f.mem),
            extra,
        };
        if o.max_parallel == Some(0) {
            return Err(usage("--max-parallel must be at least 1"));
        }
        if o.cpus_per_task == 0 {
            return Err(usage("--cpus-per-task must be at least 1"));
        }
        let values = [&o.partition, &o.time, &o.account, &o.mem];
        let texts = values.into_iter().flatten().chain(&o.extra);
        if let Some(bad) = texts
            .into_iter()
            .find(|v| v.contains('\n') || v.trim().is_empty())
        {
            return Err(usage(format!(
                "Slurm option {bad:?}: one non-empty line expected"
            )));
        }
        Ok(o)
    }
}

/// `s` quoted for sh.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The sbatch script of a submission: its options, then checks that the plan and the binary
/// are visible on the compute node, then the unit of the task.
fn script(o: &SlurmOptions, plan: &Path, magcli: &Path, logs: &Path) -> String {
    let mut s = String::from("#!/bin/sh\n#SBATCH --job-name=magcli-sweep\n");
    s.push_str(&format!("#SBATCH --output={}/%A_%a.log\n", logs.display()));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", o.cpus_per_task));
    for (key, v) in [
        ("partition", &o.partition),
        ("time", &o.time),
        ("account", &o.account),
        ("mem", &o.mem),
    ] {
        if let Some(v) = v {
            s.push_str(&format!("#SBATCH --{key}={v}\n"));
        }
    }
    for l in &o.extra {
        match l.trim_start().starts_with("#SBATCH") {
            true => s.push_str(&format!("{}\n", l.trim())),
            false => s.push_str(&format!("#SBATCH {}\n", l.trim())),
        }
    }
    let (plan, bin) = (
        sh_quote(&plan.display().to_string()),
        sh_quote(&magcli.display().to_string()),
    );
    s.push_str(&format!(
        r#"# Written by magcli sweep --launcher slurm: one array task per unit of the plan.
plan={plan}
bin={bin}
if [ ! -r "$plan" ]; then
  echo "error: the sweep plan $plan is not visible on $(hostname): the sweep's output folder must be on a file system the compute nodes share" >&2
  exit 3
fi
if [ ! -x "$bin" ]; then
  echo "error: magcli $bin is not visible on $(hostname): install it on a file system the compute nodes share" >&2
  exit 3
fi
exec "$bin" sweep-unit --plan "$plan" --unit "$SLURM_ARRAY_TASK_ID"
"#
    ));
    s
}

/// One submission: its job id and the unit of each array task.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Submission {
    job: String,
    plan: PathBuf,
    units: Vec<String>,
}

/// DIR/slurm/submissions.json: every submission into the folder, oldest first.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Submissions {
    submissions: Vec<Submission>,
}

impl Submissions {
    fn path(dir: &Path) -> PathBuf {
        dir.join("submissions.json")
    }

    fn read(dir: &Path) -> Result<Submissions> {
        match std::fs::read_to_string(Self::path(dir)) {
            Ok(t) => serde_json::from_str(&t)
                .with_context(|| format!("reading {}", Self::path(dir).display())),
            Err(_) => Ok(Submissions::default()),
        }
    }
}

/// Runs a Slurm client command, naming it when it is missing or fails.
fn slurm_command(name: &str, args: &[&str]) -> Result<std::process::Output> {
    let out = match Command::new(name).args(args).output() {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(anyhow!(
                "{name} is not on PATH: --launcher slurm needs the Slurm client commands (run \
                 the sweep on a login node of the cluster, or use --launcher local)"
            ));
        }
        other => other.with_context(|| format!("running {name}"))?,
    };
    if !out.status.success() {
        return Err(anyhow!(
            "{name} {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(out)
}

/// The state of every array task of the user's jobs in the queue, by (job id, task id).
fn queue() -> Result<BTreeMap<(String, usize), String>> {
    let out = slurm_command(
        "squeue",
        &["--me", "--noheader", "--array", "--format=%F|%K|%T"],
    )?;
    let mut q = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let f: Vec<&str> = line.trim().split('|').collect();
        if let &[job, task, state] = f.as_slice()
            && let Ok(task) = task.parse::<usize>()
        {
            q.insert((job.to_string(), task), state.to_string());
        }
    }
    Ok(q)
}

/// Writes the plan and script of submission `k` for `units` and submits the job array.
fn submit(
    sweep: &Sweep,
    out: &Path,
    units: &[&Unit],
    o: &SlurmOptions,
    k: usize,
) -> Result<Submission> {
    let dir = out.join("slurm");
    let magcli = std::env::current_exe().context("locating the magcli binary")?;
    let plan = Plan {
        out: out.to_path_buf(),
        magcli: magcli.clone(),
        version: env!("CARGO_PKG_VERSION").into(),
        base: sweep.base.clone(),
        warm_start: sweep.warm_start,
        fingerprint: sweep.loaded.fingerprint.clone(),
        units: units.iter().map(|u| (*u).clone()).collect(),
    };
    let plan_path = dir.join(format!("plan-{k}.json"));
    crate::rundir::write_json(&plan_path, &plan)?;
    let script_path = dir.join(format!("sweep-{k}.sbatch"));
    let text = script(o, &plan_path, &magcli, &dir.join("logs"));
    magcore::durable::write_atomic(&script_path, text.as_bytes())?;
    let last = units.len() - 1;
    let array = match o.max_parallel {
        Some(p) => format!("--array=0-{last}%{p}"),
        None => format!("--array=0-{last}"),
    };
    let script_arg = script_path.display().to_string();
    let res = slurm_command("sbatch", &["--parsable", &array, &script_arg])
        .context("submitting the sweep's job array")?;
    let stdout = String::from_utf8_lossy(&res.stdout);
    let job = stdout.trim().split(';').next().unwrap_or("").to_string();
    if job.is_empty() || !job.bytes().all(|b| b.is_ascii_digit()) {
        return Err(anyhow!("sbatch printed no job id: {stdout:?}"));
    }
    status(&format!(
        "submitted Slurm job {job}: {} units ({array}), logs in {}/logs/{job}_<task>.log",
        units.len(),
        dir.display()
    ));
    Ok(Submission {
        job,
        plan: plan_path,
        units: units.iter().map(|u| u.name.clone()).collect(),
    })
}

/// A status line on stderr (not with `--quiet`).
fn status(line: &str) {
    if !crate::progress::quiet() {
        eprintln!("{line}");
    }
}

/// An array task running one unit of this sweep.
struct Task<'u> {
    job: String,
    index: usize,
    unit: &'u Unit,
}

/// The Slurm launcher: submits the units not done and not queued already, then waits for
/// them (unless `--no-wait`); warm-start units go in a second array once the units they
/// start from are done (with `--no-wait`, on a later run of the same command). Errors name
/// the units whose tasks failed and their logs.
pub(super) fn run(sweep: &Sweep, units: &[Unit], o: &SlurmOptions) -> Result<()> {
    let [cold, warm] = super::unit::phases(sweep, units);
    run_units(sweep, &cold, o)?;
    if warm.is_empty() {
        return Ok(());
    }
    if cold.iter().any(|u| !u.done(sweep.out)) {
        status(&format!(
            "{} warm-start units wait for the networks they start from; run the same command \
             again when those are done",
            warm.len()
        ));
        return Ok(());
    }
    run_units(sweep, &warm, o)
}

/// Submits the units of `units` not done and not queued already, then waits for them
/// (unless `--no-wait`).
fn run_units(sweep: &Sweep, units: &[&Unit], o: &SlurmOptions) -> Result<()> {
    std::fs::create_dir_all(sweep.out)?;
    let out = std::fs::canonicalize(sweep.out)
        .with_context(|| format!("resolving {}", sweep.out.display()))?;
    let dir = out.join("slurm");
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let mut subs = Submissions::read(&dir)?;
    let mut tasks: Vec<Task> = Vec::new();
    if !subs.submissions.is_empty() {
        // Units of tasks still queued or running are left to them.
        let q = queue()?;
        for s in &subs.submissions {
            for (index, name) in s.units.iter().enumerate() {
                let queued = q.contains_key(&(s.job.clone(), index));
                if let Some(&unit) = units.iter().find(|u| &u.name == name)
                    && queued
                    && !tasks.iter().any(|t| t.unit.name == *name)
                {
                    tasks.push(Task {
                        job: s.job.clone(),
                        index,
                        unit,
                    });
                }
            }
        }
    }
    let missing: Vec<&Unit> = units
        .iter()
        .copied()
        .filter(|u| !tasks.iter().any(|t| t.unit.name == u.name) && !u.done(&out))
        .collect();
    if !missing.is_empty() {
        let s = submit(sweep, &out, &missing, o, subs.submissions.len() + 1)?;
        tasks.extend(missing.iter().enumerate().map(|(index, unit)| Task {
            job: s.job.clone(),
            index,
            unit,
        }));
        subs.submissions.push(s);
        crate::rundir::write_json(&Submissions::path(&dir), &subs)?;
    }
    if tasks.is_empty() {
        return Ok(());
    }
    if o.no_wait {
        status(&format!(
            "{} units queued or running in Slurm; run the same command again to merge what finished",
            tasks.len()
        ));
        return Ok(());
    }
    wait(&out, &dir, &tasks)
}

/// Tasks by state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Counts {
    done: usize,
    running: usize,
    pending: usize,
    failed: usize,
}

/// Waits until no task is queued or running, printing the counts when they change; fails
/// naming each failed task's unit and log.
fn wait(out: &Path, dir: &Path, tasks: &[Task]) -> Result<()> {
    let mut last = None;
    let mut poll = Duration::from_secs(1);
    loop {
        let q = queue()?;
        let mut c = Counts::default();
        let mut failed = Vec::new();
        for t in tasks {
            match q.get(&(t.job.clone(), t.index)).map(String::as_str) {
                Some("PENDING") => c.pending += 1,
                Some(_) => c.running += 1,
                None if t.unit.done(out) => c.done += 1,
                None => {
                    c.failed += 1;
                    failed.push(t);
                }
            }
        }
        if last != Some(c) {
            status(&format!(
                "slurm: {}/{} units done, {} running, {} pending, {} failed",
                c.done,
                tasks.len(),
                c.running,
                c.pending,
                c.failed
            ));
            last = Some(c);
            poll = Duration::from_secs(1);
        }
        if c.running + c.pending == 0 {
            return match failed.is_empty() {
                true => Ok(()),
                false => Err(failure(out, dir, tasks.len(), &failed)),
            };
        }
        std::thread::sleep(poll);
        poll = (poll * 2).min(Duration::from_secs(10));
    }
}

/// The error for failed tasks: each unit, its log and the log's last line.
fn failure(out: &Path, dir: &Path, total: usize, failed: &[&Task]) -> anyhow::Error {
    let mut msg = format!(
        "{} of {total} Slurm tasks failed (run the same command again to resubmit them):",
        failed.len()
    );
    for t in failed {
        let log = dir.join("logs").join(format!("{}_{}.log", t.job, t.index));
        let what = match std::fs::read_to_string(&log) {
            Ok(text) => format!(
                "{} (log {})",
                text.lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .unwrap_or("empty log"),
                log.display()
            ),
            Err(_) => format!(
                "left no log at {}: cancelled before it started, or {} is not on a file system \
                 the compute nodes share",
                log.display(),
                out.display()
            ),
        };
        msg.push_str(&format!(
            "\n  unit {} (task {}_{}): {what}",
            t.unit.name, t.job, t.index
        ));
    }
    anyhow!(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(a: &SlurmArgs, f: Option<&SlurmFile>) -> Result<SlurmOptions> {
        SlurmOptions::resolve(a, f)
    }

    #[test]
    fn flags_override_the_toml_table() {
        let file: SlurmFile =
            toml::from_str("partition = \"cpu\"\ntime = \"1:00:00\"\nextra = [\"--qos=low\"]")
                .unwrap();
        let a = SlurmArgs {
            partition: Some("gpu".into()),
            sbatch_line: vec!["#SBATCH --exclusive".into()],
            ..SlurmArgs::default()
        };
        let o = opts(&a, Some(&file)).unwrap();
        let s = script(
            &o,
            Path::new("/o/plan-1.json"),
            Path::new("/b/magcli"),
            Path::new("/o/logs"),
        );
        for l in [
            "#SBATCH --partition=gpu",
            "#SBATCH --time=1:00:00",
            "#SBATCH --qos=low",
            "#SBATCH --exclusive",
            "#SBATCH --cpus-per-task=1",
            "#SBATCH --output=/o/logs/%A_%a.log",
            "plan='/o/plan-1.json'",
            "exec \"$bin\" sweep-unit --plan \"$plan\" --unit \"$SLURM_ARRAY_TASK_ID\"",
        ] {
            assert!(s.lines().any(|x| x == l), "{l} not in\n{s}");
        }
        assert!(!s.contains("partition=cpu"));
    }

    #[test]
    fn bad_options_are_usage_errors() {
        let zero = SlurmArgs {
            max_parallel: Some(0),
            ..SlurmArgs::default()
        };
        let two_lines = SlurmArgs {
            sbatch_line: vec!["--a\n--b".into()],
            ..SlurmArgs::default()
        };
        for a in [zero, two_lines] {
            let e = opts(&a, None).unwrap_err();
            assert_eq!(crate::exit::code_for(&e), 2, "{e}");
        }
        let e = reject_flags(&SlurmArgs {
            no_wait: true,
            ..SlurmArgs::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("--launcher slurm"), "{e}");
    }

    #[test]
    fn unknown_keys_of_the_slurm_table_are_errors() {
        let e = toml::from_str::<SlurmFile>("partitio = \"cpu\"").unwrap_err();
        assert!(e.to_string().contains("unknown field"), "{e}");
    }

    #[test]
    fn sh_quote_survives_quotes() {
        assert_eq!(sh_quote("a'b c"), r"'a'\''b c'");
    }
}
