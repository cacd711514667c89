//! Presets as data: the TOML files under `configs/`, embedded in the binary.
//!
//! A preset of agent A on environment E at size P is built in layers, each a partial TOML
//! document over [`TrainConfig::default`]:
//!
//! 1. `configs/domains/<domain>.toml`: what every agent shares on the domain (budgets, the pixel
//!    encoder, GC-IQL's per-domain values);
//! 2. `configs/<agent>/<domain>.toml`: the agent's own values there, each with its source;
//! 3. for `quick` and `cpu`: `configs/sizes.toml`'s table of that name (network widths, batch,
//!    budgets), then the same-named tables of the domain and agent files.
//!
//! A domain file may name `extends = "<domain>"`: the parent's files (domain and agent) apply
//! first at every layer. `tempdata train --list-presets` prints every file.

use super::config::{AgentKind, Preset, TrainConfig};

/// Every embedded preset file: its path under `configs/` and its text.
pub const FILES: &[(&str, &str)] = &[
    ("sizes.toml", include_str!("../../configs/sizes.toml")),
    (
        "domains/pointmaze.toml",
        include_str!("../../configs/domains/pointmaze.toml"),
    ),
    (
        "domains/antmaze.toml",
        include_str!("../../configs/domains/antmaze.toml"),
    ),
    (
        "domains/antmaze-ultra.toml",
        include_str!("../../configs/domains/antmaze-ultra.toml"),
    ),
    (
        "domains/kitchen.toml",
        include_str!("../../configs/domains/kitchen.toml"),
    ),
    (
        "domains/visual-kitchen.toml",
        include_str!("../../configs/domains/visual-kitchen.toml"),
    ),
    (
        "tempdata/pointmaze.toml",
        include_str!("../../configs/tempdata/pointmaze.toml"),
    ),
    (
        "tempdata/antmaze.toml",
        include_str!("../../configs/tempdata/antmaze.toml"),
    ),
    (
        "tempdata/kitchen.toml",
        include_str!("../../configs/tempdata/kitchen.toml"),
    ),
    (
        "tempdata/visual-kitchen.toml",
        include_str!("../../configs/tempdata/visual-kitchen.toml"),
    ),
    (
        "hilp/pointmaze.toml",
        include_str!("../../configs/hilp/pointmaze.toml"),
    ),
    (
        "hilp/antmaze.toml",
        include_str!("../../configs/hilp/antmaze.toml"),
    ),
    (
        "hilp/kitchen.toml",
        include_str!("../../configs/hilp/kitchen.toml"),
    ),
    (
        "hilp/visual-kitchen.toml",
        include_str!("../../configs/hilp/visual-kitchen.toml"),
    ),
    (
        "hiql/pointmaze.toml",
        include_str!("../../configs/hiql/pointmaze.toml"),
    ),
    (
        "hiql/antmaze.toml",
        include_str!("../../configs/hiql/antmaze.toml"),
    ),
    (
        "hiql/antmaze-ultra.toml",
        include_str!("../../configs/hiql/antmaze-ultra.toml"),
    ),
    (
        "hiql/kitchen.toml",
        include_str!("../../configs/hiql/kitchen.toml"),
    ),
    (
        "hiql/visual-kitchen.toml",
        include_str!("../../configs/hiql/visual-kitchen.toml"),
    ),
    (
        "gciql/pointmaze.toml",
        include_str!("../../configs/gciql/pointmaze.toml"),
    ),
    (
        "gciql/antmaze.toml",
        include_str!("../../configs/gciql/antmaze.toml"),
    ),
    (
        "gciql/antmaze-ultra.toml",
        include_str!("../../configs/gciql/antmaze-ultra.toml"),
    ),
    (
        "gciql/kitchen.toml",
        include_str!("../../configs/gciql/kitchen.toml"),
    ),
    (
        "gciql/visual-kitchen.toml",
        include_str!("../../configs/gciql/visual-kitchen.toml"),
    ),
    (
        "mopo/pointmaze.toml",
        include_str!("../../configs/mopo/pointmaze.toml"),
    ),
    (
        "mopo/antmaze.toml",
        include_str!("../../configs/mopo/antmaze.toml"),
    ),
    (
        "mopo/antmaze-ultra.toml",
        include_str!("../../configs/mopo/antmaze-ultra.toml"),
    ),
    (
        "mopo/kitchen.toml",
        include_str!("../../configs/mopo/kitchen.toml"),
    ),
    (
        "gcbc/pointmaze.toml",
        include_str!("../../configs/gcbc/pointmaze.toml"),
    ),
    (
        "gcbc/antmaze.toml",
        include_str!("../../configs/gcbc/antmaze.toml"),
    ),
    (
        "gcbc/kitchen.toml",
        include_str!("../../configs/gcbc/kitchen.toml"),
    ),
    (
        "gcbc/visual-kitchen.toml",
        include_str!("../../configs/gcbc/visual-kitchen.toml"),
    ),
];

/// The domains that have preset files, most specific first where names overlap.
pub const DOMAINS: &[&str] = &[
    "pointmaze",
    "antmaze",
    "antmaze-ultra",
    "kitchen",
    "visual-kitchen",
];

/// The preset domain of an environment name (ours or a D4RL id).
pub fn domain_of(env: &str) -> &'static str {
    if env.starts_with("visual-") {
        "visual-kitchen"
    } else if env.contains("kitchen") {
        "kitchen"
    } else if env.starts_with("antmaze") && env.contains("ultra") {
        "antmaze-ultra"
    } else if env.starts_with("antmaze") {
        "antmaze"
    } else {
        "pointmaze"
    }
}

/// The parsed file at `path`, if there is one. The files are embedded and parsed by the tests,
/// so a failure here is a broken build.
fn file(path: &str) -> Option<toml::Table> {
    FILES.iter().find(|(p, _)| *p == path).map(|(p, text)| {
        toml::from_str(text).unwrap_or_else(|e| panic!("invariant: configs/{p} parses: {e}"))
    })
}

/// The domain and its `extends` ancestors, root first.
fn chain(domain: &str) -> Vec<String> {
    let mut out = vec![domain.to_string()];
    while let Some(parent) = file(&format!("domains/{}.toml", out[0]))
        .and_then(|t| t.get("extends").and_then(|v| v.as_str()).map(String::from))
    {
        assert!(
            !out.contains(&parent),
            "invariant: configs/domains extends {parent} in a cycle"
        );
        out.insert(0, parent);
    }
    out
}

/// Merges `overlay` into `base`: tables key by key, anything else replaced.
fn merge(base: &mut toml::Table, overlay: &toml::Table) {
    for (k, v) in overlay {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// A file's keys without the layer-structure ones (`extends`, the size tables).
fn values(t: &toml::Table) -> toml::Table {
    t.iter()
        .filter(|(k, _)| !["extends", "quick", "cpu"].contains(&k.as_str()))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

/// The table named after a size preset in a file (empty when absent).
fn size_table(t: &toml::Table, size: &str) -> toml::Table {
    t.get(size)
        .and_then(|v| v.as_table())
        .cloned()
        .unwrap_or_default()
}

/// The preset configuration of `agent` on `env` at size `preset`.
pub fn resolve(preset: Preset, agent: AgentKind, env: &str) -> TrainConfig {
    let base = TrainConfig {
        agent,
        env: env.into(),
        ..Default::default()
    };
    let toml::Value::Table(mut doc) =
        toml::Value::try_from(&base).expect("invariant: a configuration serialises")
    else {
        unreachable!("a configuration serialises to a table")
    };
    let domains = chain(domain_of(env));
    let layer = |prefix: &str| -> Vec<toml::Table> {
        domains
            .iter()
            .filter_map(|d| file(&format!("{prefix}/{d}.toml")))
            .collect()
    };
    let (domain_files, agent_files) = (layer("domains"), layer(agent.name()));
    for t in domain_files.iter().chain(&agent_files) {
        merge(&mut doc, &values(t));
    }
    if preset != Preset::Paper {
        let sizes = file("sizes.toml").expect("invariant: configs/sizes.toml is embedded");
        for t in std::iter::once(&sizes)
            .chain(&domain_files)
            .chain(&agent_files)
        {
            merge(&mut doc, &size_table(t, preset.name()));
        }
    }
    toml::Value::Table(doc)
        .try_into()
        .unwrap_or_else(|e| panic!("invariant: the preset files hold configuration keys only: {e}"))
}

/// Every preset file as the user reads it, each under a header line with its path.
pub fn listing() -> String {
    FILES
        .iter()
        .map(|(path, text)| format!("## configs/{path}\n{}\n", text.trim_end()))
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::choice::Choice;

    /// Every file on disk under configs/ is embedded, and every embedded file parses and holds
    /// configuration keys only (a typo would fail `deny_unknown_fields` here).
    #[test]
    fn every_preset_file_is_embedded_and_resolves() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut on_disk = Vec::new();
        for dir in std::fs::read_dir(&root).unwrap() {
            let dir = dir.unwrap().path();
            let entries: Vec<_> = if dir.is_dir() {
                std::fs::read_dir(&dir)
                    .unwrap()
                    .map(|e| e.unwrap().path())
                    .collect()
            } else {
                vec![dir]
            };
            for p in entries {
                on_disk.push(p.strip_prefix(&root).unwrap().display().to_string());
            }
        }
        on_disk.sort();
        let mut embedded: Vec<String> = FILES.iter().map(|(p, _)| p.to_string()).collect();
        embedded.sort();
        assert_eq!(on_disk, embedded);
        for (path, text) in FILES {
            let t: toml::Table = toml::from_str(text).unwrap_or_else(|e| panic!("{path}: {e}"));
            if let Some(parent) = t.get("extends") {
                let parent = parent.as_str().unwrap();
                assert!(DOMAINS.contains(&parent), "{path} extends {parent}");
            }
        }
        for preset in Preset::ALL {
            for agent in AgentKind::ALL {
                for d in DOMAINS {
                    let env = match *d {
                        "antmaze-ultra" => "antmaze-ultra-diverse",
                        "visual-kitchen" => "visual-kitchen-mixed",
                        "kitchen" => "kitchen-mixed",
                        "antmaze" => "antmaze-large",
                        _ => "pointmaze-umaze",
                    };
                    let c = resolve(*preset, *agent, env);
                    assert_eq!((c.agent, c.env.as_str()), (*agent, env));
                    let state_only = [AgentKind::Hiql, AgentKind::Hilp, AgentKind::Mopo];
                    if !state_only.contains(agent) || !d.starts_with("visual") {
                        c.validate()
                            .unwrap_or_else(|e| panic!("{preset:?} {agent:?} {d}: {e}"));
                    }
                }
            }
        }
    }

    #[test]
    fn environments_map_to_their_domain() {
        for (env, d) in [
            ("pointmaze-large", "pointmaze"),
            ("maze2d-umaze-v1", "pointmaze"),
            ("antmaze-large-diverse-v2", "antmaze"),
            ("antmaze-ultra", "antmaze-ultra"),
            ("kitchen-mixed-v0", "kitchen"),
            ("visual-kitchen-partial", "visual-kitchen"),
        ] {
            assert_eq!(domain_of(env), d, "{env}");
        }
        assert_eq!(chain("visual-kitchen"), ["kitchen", "visual-kitchen"]);
        assert_eq!(chain("antmaze-ultra"), ["antmaze", "antmaze-ultra"]);
    }

    /// The paper's appendix values for TempDATA on the Kitchen, at every size: skill_dim 10,
    /// autoencoder expectile 0.97, inverse temperature 3, batch 256; on pixels both expectiles 0.7.
    #[test]
    fn tempdata_kitchen_presets_carry_the_papers_appendix_values() {
        for preset in Preset::ALL {
            let k = resolve(*preset, AgentKind::Tempdata, "kitchen-mixed");
            let t = &k.tempdata;
            assert_eq!(
                (t.skill_dim, t.expectile, t.skill_temperature, k.batch_size),
                (10, 0.97, 3.0, 256),
                "{preset:?}"
            );
            let v = resolve(*preset, AgentKind::Tempdata, "visual-kitchen-mixed").tempdata;
            assert_eq!(
                (v.skill_dim, v.expectile, v.skill_expectile),
                (10, 0.7, 0.7)
            );
            let a = resolve(*preset, AgentKind::Tempdata, "antmaze-large").tempdata;
            assert_eq!(
                (a.skill_dim, a.expectile, a.skill_temperature),
                (32, 0.95, 10.0)
            );
        }
        assert!(listing().contains("## configs/tempdata/kitchen.toml\n"));
        // The paper's iterations: 10^6 on state-based tasks, 5x10^5 on pixels; HIQL and HILP
        // train the Kitchen for 500k (HIQL README).
        let budget = |agent, env| {
            let c = resolve(Preset::Paper, agent, env);
            (c.steps, c.tempdata.repr_steps)
        };
        assert_eq!(
            budget(AgentKind::Tempdata, "kitchen-mixed"),
            (1_000_000, 1_000_000)
        );
        assert_eq!(
            budget(AgentKind::Tempdata, "visual-kitchen-mixed"),
            (500_000, 500_000)
        );
        assert_eq!(
            budget(AgentKind::Tempdata, "antmaze-large"),
            (1_000_000, 1_000_000)
        );
        assert_eq!(budget(AgentKind::Hiql, "kitchen-mixed").0, 500_000);
        assert_eq!(budget(AgentKind::Hilp, "kitchen-mixed").0, 500_000);
    }

    /// HIQL's README gives GC-IQL its own values on AntMaze Ultra: 0.7, β 1, γ 0.995.
    #[test]
    fn gciql_on_antmaze_ultra_takes_hiqls_ultra_command() {
        for preset in Preset::ALL {
            let g = resolve(*preset, AgentKind::Gciql, "antmaze-ultra-diverse").gciql;
            assert_eq!(
                (g.expectile, g.temperature, g.discount, g.goals.discount),
                (0.7, 1.0, 0.995, 0.995)
            );
            let large = resolve(*preset, AgentKind::Gciql, "antmaze-large").gciql;
            assert_eq!(
                (large.expectile, large.temperature, large.discount),
                (0.9, 3.0, 0.99)
            );
        }
    }
}
