//! The flags a sweep collected each of its datasets with, kept beside the file
//! (`datasets/NAME.collect.json`). A dataset is reused by name, so without them a sweep file
//! whose collection seed or size changed would train on the data of the old flags without a
//! word; with them the sweep refuses and names both.

use std::fs;
use std::io;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::plan::PlannedDataset;

/// What `NAME.collect.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CollectedWith {
    /// `tempdata collect` flags, without `--out`, `--threads` and `--quiet`.
    collect: Vec<String>,
}

impl PlannedDataset {
    /// The `tempdata collect` flags that decide the data (the plan's, less `--quiet`), or
    /// `None` for an existing file the sweep does not collect.
    pub fn collect_flags(&self) -> Option<Vec<String>> {
        self.collect
            .as_ref()
            .map(|f| f.iter().filter(|a| *a != "--quiet").cloned().collect())
    }

    /// Where the sweep notes the flags it collected the file with.
    pub fn flags_path(&self) -> PathBuf {
        self.path.with_extension("collect.json")
    }
}

/// Notes the flags a dataset was just collected with (written atomically).
pub fn record_collected(d: &PlannedDataset) -> Result<(), crate::fsx::WriteError> {
    let Some(collect) = d.collect_flags() else {
        return Ok(());
    };
    let text = serde_json::to_string_pretty(&CollectedWith { collect })
        .expect("invariant: a list of strings serialises");
    crate::fsx::write_bytes(&d.flags_path(), format!("{text}\n").as_bytes())
}

/// What is known of an existing collected dataset before a sweep reuses it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reuse {
    /// Collected with the flags the sweep file gives now (or not collected by the sweep).
    Same,
    /// No note of its flags (collected before sweeps kept them, or by hand): it cannot be checked.
    Unchecked,
}

/// Checks that an existing dataset the sweep would collect was collected with the flags the
/// sweep file gives now. A note that does not parse, or names other flags, is an error that
/// names the file and both flag lists: the runs would otherwise train on other data than the
/// file says.
pub fn check_collected(d: &PlannedDataset) -> Result<Reuse, crate::BadUsage> {
    let Some(now) = d.collect_flags() else {
        return Ok(Reuse::Same);
    };
    let note = d.flags_path();
    let text = match fs::read_to_string(&note) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Reuse::Unchecked),
        Err(e) => return Err(crate::BadUsage(format!("reading {}: {e}", note.display()))),
    };
    let then: CollectedWith = serde_json::from_str(&text).map_err(|e| {
        crate::BadUsage(format!(
            "{}: not a note of collection flags ({e}); remove it and {} to collect the dataset again",
            note.display(),
            d.path.display()
        ))
    })?;
    if then.collect == now {
        return Ok(Reuse::Same);
    }
    Err(crate::BadUsage(format!(
        "dataset {} was collected with `{}`, and the sweep file now collects it with `{}`: \
         remove {} and {} to collect it again, or give the task's dataset another name",
        d.path.display(),
        then.collect.join(" "),
        now.join(" "),
        d.path.display(),
        note.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planned(dir: &std::path::Path, seed: &str) -> PlannedDataset {
        PlannedDataset {
            name: "umaze".into(),
            env: "antmaze-umaze".into(),
            path: dir.join("umaze.hdf5"),
            collect: Some(
                ["--env", "antmaze-umaze", "--seed", seed, "--quiet"]
                    .map(String::from)
                    .to_vec(),
            ),
        }
    }

    /// The note round-trips; a changed seed is refused naming both flag lists; a file without
    /// a note is unchecked; a damaged note is an error, not a pass.
    #[test]
    fn a_dataset_collected_with_other_flags_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let first = planned(dir.path(), "1");
        assert_eq!(check_collected(&first).unwrap(), Reuse::Unchecked);
        record_collected(&first).unwrap();
        let note = fs::read_to_string(first.flags_path()).unwrap();
        assert!(!note.contains("--quiet"), "{note}");
        assert_eq!(check_collected(&first).unwrap(), Reuse::Same);

        let e = check_collected(&planned(dir.path(), "2")).unwrap_err().0;
        assert!(
            e.contains("collected with `--env antmaze-umaze --seed 1`")
                && e.contains("now collects it with `--env antmaze-umaze --seed 2`")
                && e.contains("umaze.collect.json"),
            "{e}"
        );

        fs::write(first.flags_path(), "{\"collect\": 3}").unwrap();
        let e = check_collected(&first).unwrap_err().0;
        assert!(e.contains("not a note of collection flags"), "{e}");

        let existing = PlannedDataset {
            collect: None,
            ..first
        };
        assert_eq!(check_collected(&existing).unwrap(), Reuse::Same);
    }
}
