//! What a run directory keeps of its scenario: the hook files it names, copied beside it and
//! named relative to it, so the directory can be moved; the env kind an override switches to.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use macrpo::run::RunDir;
use macrpo::scenario;
use macrpo_python::PettingZooKind;
use std::path::Path;

/// A PettingZoo scenario in `dir/scenarios/s.toml` whose hooks are `metrics` and `scene`
/// (paths as written in the file). No Python runs: only the scenario and the run directory.
fn pettingzoo_scenario(dir: &Path, metrics: &str, scene: &str) -> scenario::Scenario {
    let file = dir.join("scenarios/s.toml");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    let text = format!(
        "[env]\nkind = \"pettingzoo\"\n[env.pettingzoo]\nmodule = \"m\"\nepisode_metrics = \"{metrics}\"\nscene = \"{scene}\"\n"
    );
    std::fs::write(&file, &text).unwrap();
    scenario::load(&file).unwrap().0
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn hooks_are_copied_into_the_run_directory_and_a_moved_directory_still_loads() {
    let tmp = tempfile::tempdir().unwrap();
    write(&tmp.path().join("scenarios/hooks/h.py"), "# inside\n");
    write(&tmp.path().join("a/h.py"), "# a\n");
    let s = pettingzoo_scenario(tmp.path(), "hooks/h.py:metrics", "../a/h.py:scene");
    let d = RunDir::create(&s, Some(&tmp.path().join("run"))).unwrap();
    let resolved = std::fs::read_to_string(d.path.join("scenario.toml")).unwrap();
    assert!(resolved.contains("episode_metrics = \"hooks/h.py:metrics\""), "{resolved}");
    assert!(resolved.contains("scene = \"files/h.py:scene\""), "{resolved}");
    assert_eq!(std::fs::read_to_string(d.path.join("hooks/h.py")).unwrap(), "# inside\n");
    assert_eq!(std::fs::read_to_string(d.path.join("files/h.py")).unwrap(), "# a\n");
    // Moved, with the originals gone, the run directory's scenario still checks out.
    std::fs::remove_dir_all(tmp.path().join("scenarios")).unwrap();
    std::fs::remove_dir_all(tmp.path().join("a")).unwrap();
    std::fs::rename(&d.path, tmp.path().join("moved")).unwrap();
    let (moved, _) = RunDir::open(&tmp.path().join("moved")).unwrap().scenario().unwrap();
    assert_eq!(moved.env.config::<PettingZooKind>().unwrap().scene, "files/h.py:scene");
    assert_eq!(moved.base_dir, tmp.path().join("moved"));
}

#[test]
fn two_outside_hooks_of_one_name_get_a_copy_each() {
    let tmp = tempfile::tempdir().unwrap();
    write(&tmp.path().join("a/h.py"), "# a\n");
    write(&tmp.path().join("b/h.py"), "# b\n");
    let s = pettingzoo_scenario(tmp.path(), "../a/h.py:metrics", "../b/h.py:scene");
    let d = RunDir::create(&s, Some(&tmp.path().join("run"))).unwrap();
    let (s2, _) = d.scenario().unwrap();
    let pz = s2.env.config::<PettingZooKind>().unwrap();
    assert_eq!((pz.episode_metrics.as_str(), pz.scene.as_str()), ("files/h.py:metrics", "files/2-h.py:scene"));
    assert_eq!(std::fs::read_to_string(d.path.join("files/h.py")).unwrap(), "# a\n");
    assert_eq!(std::fs::read_to_string(d.path.join("files/2-h.py")).unwrap(), "# b\n");
}

#[test]
fn a_run_directory_made_where_the_scenario_lies_leaves_its_hooks_intact() {
    let tmp = tempfile::tempdir().unwrap();
    write(&tmp.path().join("scenarios/hooks/h.py"), "# keep me\n");
    let s = pettingzoo_scenario(tmp.path(), "hooks/h.py:metrics", "hooks/h.py:scene");
    RunDir::create(&s, Some(&tmp.path().join("scenarios"))).unwrap();
    assert_eq!(std::fs::read_to_string(tmp.path().join("scenarios/hooks/h.py")).unwrap(), "# keep me\n");
}

#[test]
fn an_override_of_the_kind_switches_kinds() {
    let s = common::scenario_with("navigation-paper.toml", &["env.kind=left-turn", "env.left_turn.timeout_s=5.0"]);
    assert_eq!(s.env.name(), "left-turn");
    assert_eq!(s.env.config::<macrpo_native::LeftTurnKind>().unwrap().timeout_s, 5.0);
    assert!(!s.to_toml().contains("[env.navigation]"));
}
