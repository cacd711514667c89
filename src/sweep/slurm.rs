//! Slurm as the sweep's engine on a cluster: one job array with a task per unfinished run, each
//! task the same `tempdata sweep FILE --out DIR --task I` the local pool runs, on a shared path.
//! The watcher polls `squeue` and the run folders; nothing of a scheduler is re-implemented here.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::BadUsage;

/// Everything the array script needs.
#[derive(Debug, Clone)]
pub struct ArrayJob {
    pub name: String,
    /// The `tempdata` binary; compute nodes must see it at this path.
    pub binary: PathBuf,
    pub sweep_file: PathBuf,
    pub out: PathBuf,
    /// Run indices of the plan to submit.
    pub tasks: Vec<usize>,
    pub threads: usize,
    /// `--checkpoint-every` for every task, if set.
    pub checkpoint_every: Option<u64>,
    /// At most this many tasks at once (`%N`), if set.
    pub max_parallel: Option<usize>,
    /// The plan's fingerprint: a task refuses to run if the sweep file changed after submission.
    pub plan: String,
}

/// `0-3,7,9-10`: Slurm's array syntax for a sorted list of indices.
pub fn array_ranges(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    parts.join(",")
}

/// `s` as one word of a POSIX shell, whatever it holds (line breaks, quotes, `$(..)`, `;`):
/// in single quotes, inside which nothing is special, with each `'` closed, escaped and
/// reopened (`'\''`). Every string the array script hands the shell goes through here.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// A path as the script writes it: UTF-8 only, since a lossy form would name another file.
fn utf8<'a>(what: &str, path: &'a Path) -> Result<&'a str, BadUsage> {
    path.to_str().ok_or_else(|| {
        BadUsage(format!(
            "{what} {}: not UTF-8, which the Slurm script cannot name",
            path.display()
        ))
    })
}

/// A value for an `#SBATCH` line, refused where sbatch would misread it. Such lines cannot be
/// shell-quoted: sbatch parses them itself, splitting at whitespace and taking quotes, `\` and
/// `#` as its own syntax, and a line break would end the directive and start a shell command
/// (after which sbatch reads no more directives). `also` lists more characters to refuse.
fn directive<'a>(what: &str, value: &'a str, also: &str) -> Result<&'a str, BadUsage> {
    let bad =
        |c: char| c.is_control() || c.is_whitespace() || "'\"\\#".contains(c) || also.contains(c);
    match value.chars().find(|&c| bad(c)) {
        None => Ok(value),
        Some(c) => Err(BadUsage(format!(
            "{what} {value:?} holds {c:?}, which sbatch would misread on an #SBATCH line: \
             choose one without whitespace, control characters, quotes, '\\', '#'{}",
            if also.is_empty() {
                String::new()
            } else {
                format!(" or {also:?}")
            }
        ))),
    }
}

impl ArrayJob {
    /// The `sbatch` script: one array task per run, logs in `OUT/slurm/`. Refused (exit 2) when
    /// a value cannot be written into it safely ([`directive`], [`utf8`]).
    pub fn script(&self) -> Result<String, BadUsage> {
        let limit = self.max_parallel.map_or(String::new(), |n| format!("%{n}"));
        let job_name: String = format!("tempdata-{}", self.name)
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let job_name = directive("the job name", &job_name, "")?;
        // `%` starts one of sbatch's file-name patterns (`%A_%a` below).
        let out = directive("--out", utf8("--out", &self.out)?, "%")?;
        let logs = Path::new(out).join("slurm");
        Ok(format!(
            "#!/bin/bash\n\
             # {job_name}: one array task per run (written by `tempdata sweep --slurm`).\n\
             #SBATCH --job-name={job_name}\n\
             #SBATCH --array={array}{limit}\n\
             #SBATCH --ntasks=1\n\
             #SBATCH --cpus-per-task={threads}\n\
             #SBATCH --output={logs}/%A_%a.log\n\
             #SBATCH --open-mode=append\n\
             set -euo pipefail\n\
             export RAYON_NUM_THREADS={threads}\n\
             exec {binary} sweep {file} --out {out} --task \"$SLURM_ARRAY_TASK_ID\" --plan {plan} --threads {threads}{every}\n",
            array = array_ranges(&self.tasks),
            threads = self.threads,
            every = self
                .checkpoint_every
                .map_or(String::new(), |n| format!(" --checkpoint-every {n}")),
            binary = shell_quote(utf8("the tempdata binary", &self.binary)?),
            file = shell_quote(utf8("the sweep file", &self.sweep_file)?),
            logs = logs.display(),
            out = shell_quote(out),
            plan = shell_quote(&self.plan),
        ))
    }
}

/// A Slurm command that failed or is missing.
#[derive(Debug, thiserror::Error)]
#[error("{command}: {why}")]
pub struct SlurmError {
    pub command: String,
    pub why: String,
}

crate::error_kind!(SlurmError);

impl SlurmError {
    /// A cluster that refused or failed the job is neither bad usage nor bad input (exit 1).
    pub fn kind(&self) -> crate::ErrorKind {
        crate::ErrorKind::Internal
    }
}

fn run(cmd: &mut Command) -> Result<String, SlurmError> {
    let command = format!("{cmd:?}").replace('"', "");
    let out = cmd.output().map_err(|e| SlurmError {
        command: command.clone(),
        why: format!("{e} (is Slurm installed, and sbatch/squeue on PATH?)"),
    })?;
    if !out.status.success() {
        return Err(SlurmError {
            command,
            why: format!(
                "{}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Submits the script with `sbatch --parsable` and returns the job id.
pub fn submit(script: &Path, extra_args: &[String]) -> Result<String, SlurmError> {
    let out = run(Command::new("sbatch")
        .arg("--parsable")
        .args(extra_args)
        .arg(script))?;
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SlurmError {
            command: "sbatch --parsable".into(),
            why: format!("unexpected answer {:?}", out.trim()),
        });
    }
    Ok(id)
}

/// Array tasks of job `id` that are still pending or running.
pub fn live_tasks(id: &str) -> Result<usize, SlurmError> {
    match run(Command::new("squeue").args(["-h", "-r", "-j", id, "-o", "%i %T"])) {
        Ok(out) => Ok(out.lines().filter(|l| !l.trim().is_empty()).count()),
        // Once a finished job is purged from the controller, squeue no longer knows its id.
        Err(e) if e.why.contains("Invalid job id") => Ok(0),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges_compress_consecutive_indices() {
        assert_eq!(array_ranges(&[0, 1, 2, 3, 7, 9, 10]), "0-3,7,9-10");
        assert_eq!(array_ranges(&[5]), "5");
        assert_eq!(array_ranges(&[]), "");
    }

    #[test]
    fn script_runs_each_task_with_the_same_command_as_the_pool() {
        let job = ArrayJob {
            name: "long horizon".into(),
            binary: "/opt/tempdata".into(),
            sweep_file: "/s/it's.toml".into(),
            out: "/shared/out".into(),
            tasks: vec![0, 1, 4],
            threads: 2,
            checkpoint_every: None,
            max_parallel: Some(8),
            plan: "0123abcd".into(),
        };
        let s = job.script().unwrap();
        assert!(s.starts_with("#!/bin/bash\n"), "{s}");
        assert!(s.contains("#SBATCH --array=0-1,4%8\n"), "{s}");
        assert!(
            s.contains("#SBATCH --job-name=tempdata-long_horizon\n"),
            "{s}"
        );
        assert!(s.contains("#SBATCH --cpus-per-task=2\n"), "{s}");
        assert!(
            s.contains("#SBATCH --output=/shared/out/slurm/%A_%a.log\n"),
            "{s}"
        );
        assert!(s.contains("exec '/opt/tempdata' sweep '/s/it'\\''s.toml' --out '/shared/out' --task \"$SLURM_ARRAY_TASK_ID\" --plan '0123abcd' --threads 2\n"), "{s}");
    }

    fn job(out: &str) -> ArrayJob {
        ArrayJob {
            name: "t".into(),
            binary: "/opt/tempdata".into(),
            sweep_file: "/s/t.toml".into(),
            out: out.into(),
            tasks: vec![0, 2],
            threads: 1,
            checkpoint_every: None,
            max_parallel: None,
            plan: "0123abcd".into(),
        }
    }

    /// What a stranger's sweep file or path might hold to break out of a shell word.
    const HOSTILE: [&str; 17] = [
        "exp1\ntouch pwned #",
        "it's",
        "'",
        "a'\\''b",
        "$(touch pwned)",
        "`touch pwned`",
        "a; touch pwned",
        "a && touch pwned | cat",
        "two words",
        "tab\there",
        "cr\rhere",
        "\"dq\" $HOME ${x} \\ * ?",
        "~",
        "!! -n",
        "",
        "\n",
        "é 日本",
    ];

    #[test]
    fn shell_quote_gives_the_shell_back_one_unchanged_word() {
        let dir = tempfile::tempdir().unwrap();
        for s in HOSTILE {
            // One NUL per word: a string split into words would print several.
            let out = Command::new("bash")
                .arg("-c")
                .arg(format!("printf '%s\\0' {}", shell_quote(s)))
                .current_dir(dir.path())
                .output()
                .unwrap();
            assert!(out.status.success(), "{s:?}: {out:?}");
            assert_eq!(out.stdout, format!("{s}\0").as_bytes(), "{s:?}");
        }
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "a quoted string ran a command"
        );
    }

    /// A binary, sweep file or plan holding line breaks, quotes and command substitutions
    /// reaches `tempdata` as the same arguments: the script parses, keeps every `#SBATCH` line
    /// before its first command (sbatch reads no directive after it) and runs nothing else.
    #[test]
    fn hostile_paths_cannot_add_commands_to_the_script() {
        use std::os::unix::ffi::OsStrExt;
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let binary = dir.path().join("bin $(touch pwned) `touch pwned`;\n'x'");
        std::fs::write(&binary, "#!/bin/sh\nprintf '%s\\0' \"$@\"\n").unwrap();
        std::fs::set_permissions(&binary, std::fs::Permissions::from_mode(0o755)).unwrap();
        let out = dir.path().join("out");
        let job = ArrayJob {
            binary,
            sweep_file: dir.path().join("s'\ntouch pwned #$(id).toml"),
            plan: "ab'\ntouch pwned".into(),
            ..job(out.to_str().unwrap())
        };
        let script = job.script().unwrap();
        let path = dir.path().join("job.sbatch");
        std::fs::write(&path, &script).unwrap();
        let check = Command::new("bash").arg("-n").arg(&path).output().unwrap();
        assert!(check.status.success(), "{check:?}\n{script}");
        let lines: Vec<&str> = script.lines().collect();
        let first_command = lines.iter().position(|l| !l.starts_with('#')).unwrap();
        assert_eq!(
            lines[..first_command]
                .iter()
                .filter(|l| l.starts_with("#SBATCH "))
                .count(),
            6,
            "{script}"
        );
        assert!(
            lines[first_command..]
                .iter()
                .all(|l| !l.starts_with("#SBATCH")),
            "{script}"
        );

        let ran = Command::new("bash")
            .arg(&path)
            .env("SLURM_ARRAY_TASK_ID", "2")
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(ran.status.success(), "{ran:?}");
        let args: Vec<&[u8]> = ran.stdout.split(|&b| b == 0).collect();
        let want: Vec<&[u8]> = vec![
            b"sweep",
            job.sweep_file.as_os_str().as_bytes(),
            b"--out",
            out.as_os_str().as_bytes(),
            b"--task",
            b"2",
            b"--plan",
            job.plan.as_bytes(),
            b"--threads",
            b"1",
            b"",
        ];
        assert_eq!(args, want);
        assert!(
            !dir.path().join("pwned").exists(),
            "the script ran an injected command"
        );
    }

    /// `#SBATCH` lines are parsed by sbatch, not the shell, so what would break them is refused.
    #[test]
    fn out_folders_sbatch_would_misread_are_refused() {
        for out in [
            "/shared/out\ntouch pwned",
            "/shared/out\r",
            "/my runs",
            "/a\tb",
            "/a#b",
            "/a'b",
            "/a\"b",
            "/a\\b",
            "/a%jb",
            "/a\u{85}b",
        ] {
            let e = job(out).script().unwrap_err().0;
            assert!(e.starts_with(&format!("--out {out:?} holds")), "{e}");
        }
        job("/shared/it-is_fine.v2/out").script().unwrap();
    }
}
