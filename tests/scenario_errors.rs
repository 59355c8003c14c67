//! Mistakes in scenario files are errors that name the file, line, column and field.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use macrpo::scenario::{self, ScenarioError};
use std::path::{Path, PathBuf};

const HEAD: &str = "name = \"t\"\n[env]\nkind = \"navigation\"\n";

fn err(body: &str) -> ScenarioError {
    let text = format!("{HEAD}{body}");
    scenario::parse(Path::new("bad.toml"), &text).unwrap_err()
}

/// `(line, column, field, words of the message)`.
fn expect(e: &ScenarioError, line: usize, column: usize, field: &str, words: &str) {
    let shown = e.to_string();
    assert_eq!(e.file, Path::new("bad.toml"), "{shown}");
    assert_eq!((e.line, e.column), (line, column), "{shown}");
    assert_eq!(e.field, field, "{shown}");
    assert!(e.message.contains(words), "{shown}");
    assert!(shown.starts_with(&format!("bad.toml:{line}:{column}: ")), "{shown}");
}

#[test]
fn syntax_error() {
    let e = err("[algorithm]\nbeta = 1.0\nvariant = \"lstm-icf\n");
    assert_eq!(e.line, 6, "{e}");
    assert!(e.column > 0, "{e}");
}

#[test]
fn duplicate_key() {
    let e = err("[algorithm]\nbeta = 1.0\nbeta = 0.5\n");
    assert_eq!(e.line, 6, "{e}");
}

#[test]
fn unknown_key() {
    expect(&err("[algorithm]\nbetta = 1.0\n"), 5, 1, "algorithm.betta", "unknown field `betta`");
}

#[test]
fn unknown_section() {
    expect(&err("[algorythm]\nbeta = 1.0\n"), 4, 2, "algorythm", "unknown field `algorythm`");
}

#[test]
fn wrong_type() {
    expect(&err("[algorithm]\nepochs = \"ten\"\n"), 5, 10, "algorithm.epochs", "invalid type");
}

#[test]
fn negative_count() {
    expect(&err("[run]\nenvs = -3\n"), 5, 8, "run.envs", "invalid value");
}

#[test]
fn out_of_range_algorithm_value() {
    expect(&err("[algorithm]\ngamma = 0.9\nbeta = 1.5\n"), 6, 1, "algorithm.beta", "must be in [0, 1]");
}

#[test]
fn out_of_range_run_value() {
    expect(&err("[run]\nenvs = 0\n"), 5, 1, "run.envs", "at least 1");
}

#[test]
fn out_of_range_env_value() {
    expect(&err("[env.navigation]\nagents = 0\n"), 5, 1, "env.navigation.agents", "between 1 and 64");
}

#[test]
fn unknown_variant() {
    expect(&err("[algorithm]\nvariant = \"lstm-xyz\"\n"), 5, 11, "algorithm.variant", "unknown variant `lstm-xyz`");
}

#[test]
fn unknown_env_kind() {
    let text = "[env]\nkind = \"carla\"\n";
    let e = scenario::parse(Path::new("bad.toml"), text).unwrap_err();
    expect(&e, 2, 8, "env.kind", "unknown variant `carla`");
}

#[test]
fn wrong_type_in_an_env_table_points_at_the_value() {
    expect(&err("[env.navigation]\nagents = \"three\"\n"), 5, 10, "env.navigation.agents", "invalid type");
}

#[test]
fn wrong_type_in_an_inline_env_table_points_at_the_value() {
    let text = "[env]\nkind = \"navigation\"\nnavigation = { agents = \"three\" }\n";
    let e = scenario::parse(Path::new("bad.toml"), text).unwrap_err();
    expect(&e, 3, 25, "env.navigation.agents", "invalid type");
}

#[test]
fn unknown_key_in_an_env_table() {
    expect(&err("[env.navigation]\nagents = 3\nagentz = 3\n"), 6, 1, "env.navigation.agentz", "unknown field `agentz`");
}

#[test]
fn a_table_of_another_env_kind_is_an_error_naming_it() {
    let e = err("[env.navigation]\nagents = 3\n[env.pettingzoo]\nmodule = \"x\"\n");
    expect(&e, 6, 6, "env.pettingzoo", "belongs to kind `pettingzoo`");
    assert!(e.message.contains("[env.navigation]"), "{e}");
    let e = err("[env.carla]\nmap = 1\n");
    expect(&e, 4, 6, "env.carla", "unknown field `carla`");
}

#[test]
fn a_resolved_scenario_holds_only_the_chosen_kind() {
    let s = common::scenario_with("unprotected-left.toml", &[]);
    let text = s.to_toml();
    assert!(text.contains("[env.left_turn]") && text.contains("kind = \"left-turn\""), "{text}");
    assert!(!text.contains("[env.navigation]") && !text.contains("pettingzoo"), "{text}");
    assert_eq!(scenario::parse(Path::new("again.toml"), &text).unwrap().to_toml(), text);
}

#[test]
fn a_run_directory_field_in_the_old_place_says_where_it_moved() {
    expect(&err("[run]\noutput_dir = \"runs\"\n"), 5, 1, "run.output_dir", "moved to `output.dir`");
}

#[test]
fn missing_env_section() {
    let e = scenario::parse(Path::new("bad.toml"), "[run]\nenvs = 2\n").unwrap_err();
    assert!(e.message.contains("missing field `env`"), "{e}");
    assert!(e.line >= 1, "{e}");
}

#[test]
fn missing_file() {
    let e = scenario::load(Path::new("/nonexistent/dir/s.toml")).unwrap_err();
    assert_eq!(e.file, Path::new("/nonexistent/dir/s.toml"));
    assert!(e.to_string().starts_with("/nonexistent/dir/s.toml: cannot read"), "{e}");
}

#[test]
fn bad_overrides_name_the_override() {
    let path = common::repo().join("scenarios/navigation.toml");
    let (_, text) = scenario::load(&path).unwrap();
    for (ov, field, words) in [
        ("run.iterations=abc", "run.iterations", "invalid type"),
        ("run.iterations=0", "run.iterations", "at least 1"),
        ("algorithm.betta=1", "algorithm.betta", "unknown field"),
        ("algorithm.beta", "", "KEY=VALUE"),
        ("algorithm.beta.x=1", "algorithm.beta.x", "not a section"),
    ] {
        let e = scenario::apply_overrides(&path, &text, &[ov.to_string()]).unwrap_err();
        assert_eq!(e.file, Path::new(&format!("--set {ov}")), "{e}");
        assert_eq!(e.field, field, "{e}");
        assert!(e.message.contains(words), "{ov}: {e}");
    }
    let (s, _) =
        scenario::apply_overrides(&path, &text, &["algorithm.variant=ff-nic".into(), "run.iterations=3".into()])
            .unwrap();
    assert_eq!(s.run.iterations, 3);
    assert_eq!(s.algorithm.variant, macrpo_core::Variant::FfNic);
    // Fields that go together are checked once all overrides are in, in either order; an error
    // among several names the override that sets its field.
    let metric = ["output.best_metric=mean_delay_s".to_string(), "output.best_direction=lower".to_string()];
    for order in [[0, 1], [1, 0]] {
        let ov: Vec<String> = order.iter().map(|&k| metric[k].clone()).collect();
        let (s, _) = scenario::apply_overrides(&path, &text, &ov).unwrap();
        assert_eq!(
            (s.output.best_metric.as_str(), s.output.best_direction),
            ("mean_delay_s", Some(macrpo::scenario::BestDirection::Lower))
        );
    }
    let e = scenario::apply_overrides(&path, &text, &["run.iterations=0".into(), "run.seed=4".into()]).unwrap_err();
    assert_eq!((e.file.as_path(), e.field.as_str()), (Path::new("--set run.iterations=0"), "run.iterations"), "{e}");
    let e = scenario::apply_overrides(&path, &text, &[metric[0].clone(), "run.seed=4".into()]).unwrap_err();
    assert_eq!((e.file, e.field.as_str()), (PathBuf::from(format!("--set {}", metric[0])), "output.best_direction"));
}

#[test]
fn switching_the_kind_of_a_file_with_stages_names_the_stage_and_the_way_out() {
    // navigation.toml's curriculum sets `env.navigation.spawn_half_width`, which a left turn
    // does not have: the error names the stage's key and how to drop the stages.
    let path = common::repo().join("scenarios/navigation.toml");
    let (_, text) = scenario::load(&path).unwrap();
    let e = scenario::apply_overrides(&path, &text, &["env.kind=left-turn".into()]).unwrap_err();
    assert_eq!(e.file, Path::new("--set env.kind=left-turn"), "{e}");
    assert_eq!(e.field, "curriculum[0].set.env.navigation.spawn_half_width", "{e}");
    assert!(e.message.contains("stage `close quarters`") && e.message.contains("--set curriculum=[]"), "{e}");
    for order in [["env.kind=left-turn", "curriculum=[]"], ["curriculum=[]", "env.kind=left-turn"]] {
        let ov: Vec<String> = order.iter().map(|s| s.to_string()).collect();
        let (s, _) = scenario::apply_overrides(&path, &text, &ov).unwrap();
        assert_eq!((s.env.name(), s.curriculum.len()), ("left-turn", 0), "{order:?}");
    }
}

#[test]
fn shipped_scenarios_are_valid_and_navigation_has_the_papers_settings() {
    use macrpo_core::{advantage::DeltaForm, config::ReturnTarget};
    for f in ["navigation.toml", "navigation-paper.toml", "navigation-quick.toml"] {
        scenario::load(&common::repo().join("scenarios").join(f)).unwrap();
    }
    for f in ["navigation.toml", "navigation-paper.toml"] {
        let s = common::scenario_with(f, &[]);
        let a = &s.algorithm;
        assert_eq!(
            (a.actor_hidden, a.critic_hidden, a.batch_windows, a.epochs, a.sequence_length),
            (128, 128, 1500, 10, 3),
            "{f}"
        );
        assert_eq!(
            (a.gamma, a.gae_lambda, a.clip, a.max_grad_norm, a.entropy_coef, a.actor_lr),
            (0.99, 0.95, 0.2, 1.0, 0.01, 5e-3),
            "{f}"
        );
        let nav = s.env.config::<macrpo_native::NavigationKind>().unwrap();
        // Identity by landmark order, not by an index (README, "Results"): the observation
        // keeps the paper's 18 numbers.
        assert!(!nav.observe_agent_id && nav.own_landmark_first && nav.count_self_collision, "{f}");
    }
    // The shipped default: eq. 3-6 in their consistent forms at beta 0 and iterations of a
    // twentieth of the original code's size, 2700 of them with the cosine over as many, what comes
    // closest to the paper's score in 60 minutes (README, "Results").
    let s = common::scenario_with("navigation.toml", &[]);
    assert_eq!((s.algorithm.beta, s.algorithm.delta_form), (0.0, DeltaForm::Normalised));
    assert_eq!(s.algorithm.return_target, ReturnTarget::DiscountedOwn);
    assert_eq!((s.run.envs, s.run.steps_per_iteration, s.algorithm.lr_horizon), (20, 125, 2700));
    // A curriculum of close quarters (reports/navigation): agents and landmarks start in a
    // smaller square first, and the last stage trains on the paper's env exactly, so the
    // evaluations from its ramp's end on are the paper's benchmark.
    let path = common::repo().join("scenarios/navigation.toml");
    let nav = |s: &scenario::Scenario| s.env.config::<macrpo_native::NavigationKind>().unwrap().clone();
    let first = scenario::stage_scenario(&path, &s, 0).unwrap();
    assert_eq!(nav(&first).spawn_half_width, 0.5);
    assert_eq!(s.curriculum[0].promote.as_ref().map(|p| p.after_iterations), Some(600));
    let last = scenario::stage_scenario(&path, &s, s.curriculum.len() - 1).unwrap();
    assert_eq!(s.curriculum.last().map(|st| st.ramp_iterations), Some(300));
    let without = common::scenario_with("navigation.toml", &["curriculum=[]"]);
    assert!(without.curriculum.is_empty());
    assert_eq!(nav(&last), nav(&without));
    assert_eq!(nav(&without).spawn_half_width, 1.0);
    // The paper's estimators and beta, the original code's iteration size.
    let s = common::scenario_with("navigation-paper.toml", &[]);
    assert_eq!((s.algorithm.beta, s.algorithm.delta_form), (1.0, DeltaForm::Paper));
    assert_eq!(s.algorithm.return_target, ReturnTarget::Discounted);
    assert_eq!((s.run.envs, s.run.steps_per_iteration), (20, 2500));
}

#[test]
fn shipped_multiwalker_has_the_papers_settings_and_carries_episodes_across_iterations() {
    let s = common::scenario_with("multiwalker.toml", &[]);
    let a = &s.algorithm;
    // The paper's appendix A, "Multi-Walker" column.
    assert_eq!((a.actor_hidden, a.critic_hidden, a.batch_windows, a.epochs, a.sequence_length), (32, 32, 32, 4, 40));
    assert_eq!((a.beta, a.gamma, a.gae_lambda, a.clip, a.entropy_coef), (1.0, 0.99, 0.95, 0.3, 0.01));
    assert_eq!((a.actor_lr, a.critic_lr, a.max_grad_norm), (1e-3, 1e-3, 1.0));
    // 250 joint steps an iteration with episodes carried across iterations, where the
    // original code's 2500 walker turns were 833 joint steps (reports/multiwalker/steps-833
    // has that run, with resets). One evaluation of 100 episodes every tenth iteration, every
    // 50,000 joint steps (the original evaluated after each).
    assert_eq!((s.run.envs, s.run.steps_per_iteration, s.run.eval_every, s.run.eval_episodes), (20, 250, 10, 100));
    assert!(s.run.carry_episodes);
    // The original's initial deviation of 1, bounded there (the paper leaves it unbounded), and
    // evaluation of the policy as trained, sampling its actions (the paper's plays the raw mean).
    assert_eq!((a.initial_log_std, a.max_log_std), (0.0, Some(0.0)));
    assert_eq!(s.run.eval_action, macrpo_core::EvalAction::Sample);
}

/// More stages than the cap is one error at the first stage past it; as many as the cap parse
/// (each stage applied to the one before it, however many there are).
#[test]
fn curriculum_stages_past_the_cap_are_refused_where_the_first_extra_one_starts() {
    let stages = |n: usize| (0..n).map(|k| format!("[[curriculum]]\nname = \"s{k}\"\n")).collect::<String>();
    let e = err(&stages(scenario::MAX_STAGES + 1));
    expect(&e, 4 + 2 * scenario::MAX_STAGES, 1, "curriculum", "has 1001 stages; at most 1000");
    let text = format!("{HEAD}{}", stages(scenario::MAX_STAGES));
    assert_eq!(scenario::parse(Path::new("ok.toml"), &text).unwrap().curriculum.len(), scenario::MAX_STAGES);
}
