"""What every environment writes in a run's files, read and checked: the episodes of trajectories.jsonl, the
generic fields of evaluation.json, summary.json, and the names of the run's actions.

A kind's module reads what its environment adds (its Kind's parse_episode and parse_evaluation_fields). Layers only
look down: run_files imports inputs only.
"""

import os

from .inputs import (MAX_ACTIONS, MAX_AGENTS, MAX_COUNT, MAX_EPISODE_STEPS, MAX_EPISODES, MAX_ITERATIONS, MAX_SEED,
                     MEAN_ACTION_COLUMN_PREFIX, MIN_ACTIONS, PROBABILITY_TOLERANCE, InputError, key_names,
                     load_json_object, optional_integer, optional_string, parse_json, quoted, read_text,
                     require_integer, require_key, require_list, require_name, require_number,
                     require_probabilities, require_probability)

# Every environment's episodes have these (src/analysis/characterization.cc); a kind's module reads what it adds.
TRAJECTORY_EPISODE_KEYS = ("episode", "steps", "terminated", "agents")
TRAJECTORY_AGENT_KEYS = ("prior", "actions", "return")
EVALUATION_AGENT_KEYS = ("prior", "action_frequencies", "forbidden_actions")
# Figures an environment may not define (success), or only newer evaluations have: absent or null, not shown.
EVALUATION_AGENT_OPTIONAL_NUMBERS = ("success_rate", "optimal_fraction", "mean_policy_kl", "mean_policy_tv")
# Of those, the ones that are a fraction of the episodes or a total variation, so in [0, 1]; the rest only >= 0.
EVALUATION_AGENT_FRACTIONS = ("success_rate", "optimal_fraction", "mean_policy_tv")
# evaluation.json's "action_kind" (characterization.cc): an action a step, or weights on the simplex, whose agents
# have these besides.
DISCRETE, SIMPLEX = "discrete", "simplex"
ACTION_KINDS = (DISCRETE, SIMPLEX)
SIMPLEX_AGENT_KEYS = ("mean_weights", "time_held", "max_forbidden_weight", "held_weight_tolerance")
# Mean weights sum to 1 up to the rounding of their sums over every step.
WEIGHT_SUM_TOLERANCE = 1e-5


# ---------------------------------------------------------------------------
# trajectories.jsonl: what every environment's episodes have


def require_actions(value, where, action_count):
    """Action indices below `action_count` (None where no file names the run's actions: below imbue's limit)."""
    high = (MAX_ACTIONS if action_count is None else action_count) - 1
    return [require_integer(a, f"{where}[{k}]", 0, high)
            for k, a in enumerate(require_list(value, where, most=MAX_EPISODE_STEPS))]


def parse_trajectory_agent(obj, where, action_count):
    """An agent of any environment's episode: only what every environment writes (`action_count` as for
    require_actions)."""
    for key in TRAJECTORY_AGENT_KEYS:
        require_key(obj, key, where)
    if action_count is None:
        require_list(obj["prior"], f"{where}.prior", most=MAX_ACTIONS)
    return {
        "prior": require_probabilities(obj["prior"], f"{where}.prior", action_count),
        "actions": require_actions(obj["actions"], f"{where}.actions", action_count),
        "return": require_number(obj["return"], f"{where}.return"),
    }


def require_agents(value, where):
    agents = require_list(value, where, most=MAX_AGENTS)
    if not agents:
        raise InputError(f"{where} is empty")
    return agents


def require_episode_number(value, where):
    # Numbered from 0 within one evaluation; concatenated files repeat numbers, never exceed the largest count.
    return require_integer(value, where, 0, MAX_EPISODES)


def parse_episode(obj, where, action_count):
    """One line of trajectories.jsonl, as every environment writes it: a kind without a parser of its own (its
    episodes are checked, not drawn)."""
    for key in TRAJECTORY_EPISODE_KEYS:
        require_key(obj, key, where)
    require_integer(obj["steps"], f"{where}: steps", 0, MAX_EPISODE_STEPS)
    agents = require_agents(obj["agents"], f"{where}: agents")
    return {
        "episode": require_episode_number(obj["episode"], f"{where}: episode"),
        "agents": [parse_trajectory_agent(a, f"{where}: agents[{i}]", action_count) for i, a in enumerate(agents)],
    }



def load_trajectories(path, action_count, kind, kind_source):
    """The episodes of trajectories.jsonl, each read by the run's kind (`kind`, a Kind) with its parse_episode;
    `kind_source` says which file named the kind (for messages).

    Every line of one evaluation has the same keys, and those that name an environment ("env") name the run's:
    a line unlike the first, or of another kind, is from another run."""
    episodes = []
    first_keys = None
    for line_number, line in enumerate(read_text(path, "written by 'imbue eval RUN_DIR --trajectories FILE'")
                                       .splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path} line {line_number}"
        obj = parse_json(line, where)
        if isinstance(obj, dict) and "env" in obj and obj["env"] != kind.name:
            raise InputError(f"{where}: an episode of environment {quoted(obj['env'])}, but {kind_source} has "
                             f"environment \"{kind.name}\": are they from the same run?")
        episodes.append(kind.parse_episode(obj, where, action_count))
        if first_keys is None:
            first_keys = set(obj)
        elif set(obj) != first_keys:
            extra, lacking = set(obj) - first_keys, first_keys - set(obj)
            difference = f"has {key_names(extra)}" if extra else f"lacks {key_names(lacking)}"
            raise InputError(f"{where}: {difference}, unlike the first episode: are the lines from the same run?")
        if len(episodes[-1]["agents"]) != len(episodes[0]["agents"]):
            raise InputError(f"{where}: {len(episodes[-1]['agents'])} agents, the first episode has "
                             f"{len(episodes[0]['agents'])}")
    if not episodes:
        raise InputError(f"{path}: holds no episodes")
    return episodes


# ---------------------------------------------------------------------------
# evaluation.json and summary.json


def require_per_action(value, where, action_names):
    """A list with one probability (or frequency) per action."""
    if isinstance(value, list) and len(value) != len(action_names):
        raise InputError(f"{where}: expected {len(action_names)} entries, one per action "
                         f"({', '.join(action_names)}), found {len(value)}")
    return require_probabilities(value, where, len(action_names))


def optional_number(obj, key, where):
    """None where the key is absent or null: a figure this environment or this evaluation does not give.

    Rates and total variations are in [0, 1]; a KL divergence is only >= 0 (both up to rounding)."""
    value = obj.get(key)
    if value is None:
        return None
    if key in EVALUATION_AGENT_FRACTIONS:
        return require_probability(value, f"{where}.{key}")
    return max(0.0, require_number(value, f"{where}.{key}", -PROBABILITY_TOLERANCE))


def parse_held_weights(obj, where, action_names):
    """What an agent of weights (simplex actions under the deterministic policy) has besides: each class's mean
    weight and the share of steps it was held (its weight above the tolerance), and the largest weight a class the
    prior forbids had."""
    for key in SIMPLEX_AGENT_KEYS:
        require_key(obj, key, where)
    mean_weights = require_per_action(obj["mean_weights"], f"{where}.mean_weights", action_names)
    if abs(sum(mean_weights) - 1) > WEIGHT_SUM_TOLERANCE:
        raise InputError(f"{where}.mean_weights: weights summing to {sum(mean_weights):.6g}, expected 1")
    return {"mean_weights": mean_weights,
            "time_held": require_per_action(obj["time_held"], f"{where}.time_held", action_names),
            "max_forbidden_weight": require_probability(obj["max_forbidden_weight"], f"{where}.max_forbidden_weight"),
            "held_weight_tolerance": require_probability(obj["held_weight_tolerance"],
                                                         f"{where}.held_weight_tolerance")}


def parse_evaluation_agent(obj, where, action_names, action_kind=DISCRETE):
    """An agent's characterization; "held_weights" (parse_held_weights) for a run of weights, else None."""
    for key in EVALUATION_AGENT_KEYS:
        require_key(obj, key, where)
    agent = {
        "prior": require_per_action(obj["prior"], f"{where}.prior", action_names),
        "action_frequencies": require_per_action(obj["action_frequencies"], f"{where}.action_frequencies",
                                                 action_names),
        "forbidden_actions": require_integer(obj["forbidden_actions"], f"{where}.forbidden_actions", 0, MAX_COUNT),
        "mean_policy": (None if obj.get("mean_policy") is None
                        else require_per_action(obj["mean_policy"], f"{where}.mean_policy", action_names)),
        "held_weights": parse_held_weights(obj, where, action_names) if action_kind == SIMPLEX else None,
    }
    for key in EVALUATION_AGENT_OPTIONAL_NUMBERS:
        agent[key] = optional_number(obj, key, where)
    agent["contract"] = parse_contract(obj.get("contract"), f"{where}.contract")
    return agent


def parse_contract(obj, where):
    """The agent's contract verdict (characterization.cc's ContractJson), or None where the evaluation has none:
    whether it holds, and how each term was established."""
    if obj is None:
        return None
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected an object")
    holds = require_key(obj, "holds", where)
    if not isinstance(holds, bool):
        raise InputError(f"{where}.holds: expected true or false, got {quoted(holds)}")
    mean_holds = obj.get("mean_holds")
    if mean_holds is not None and not isinstance(mean_holds, bool):
        raise InputError(f"{where}.mean_holds: expected true, false or null, got {quoted(mean_holds)}")
    return {"holds": holds, "mean_holds": mean_holds,
            "policy": require_name(require_key(obj, "policy", where), f"{where}.policy"),
            "mean_policy_tv": require_probability(require_key(obj, "mean_policy_tv", where), f"{where}.mean_policy_tv"),
            "forbidden_probability": require_probability(require_key(obj, "forbidden_probability", where),
                                                         f"{where}.forbidden_probability"),
            "forbidden_established": require_name(require_key(obj, "forbidden_established", where),
                                                  f"{where}.forbidden_established")}


def parse_action_kind(obj, path):
    """How the evaluated policy acted: one action a step ("discrete", and files from before the key), or weights on
    the simplex ("simplex": a simplex environment under the deterministic policy)."""
    kind = optional_string(obj, "action_kind", path)
    if kind is None:
        return DISCRETE
    if kind not in ACTION_KINDS:
        raise InputError(f"{path}: action_kind: {quoted(kind)}, expected one of {', '.join(ACTION_KINDS)}")
    return kind


def parse_evaluation(obj, path, action_names):
    """evaluation.json, already read as a JSON object, of a run whose actions are `action_names`."""
    episodes = require_integer(require_key(obj, "episodes", path), f"{path}: episodes", 0, MAX_EPISODES)
    agents = require_agents(require_key(obj, "agents", path), f"{path}: agents")
    action_kind = parse_action_kind(obj, path)
    return {"episodes": episodes, "seed": optional_integer(obj, "seed", path, 0, MAX_SEED),
            "env": optional_string(obj, "env", path), "policy": optional_string(obj, "policy", path),
            "action_kind": action_kind,
            "agents": [parse_evaluation_agent(a, f"{path}: agents[{i}]", action_names, action_kind)
                       for i, a in enumerate(agents)]}


def load_evaluation_object(path):
    return load_json_object(path, "written by 'imbue eval RUN_DIR --json-out evaluation.json'")


def parse_action_names(value, where):
    names = require_list(value, where, most=MAX_ACTIONS)
    if not names:
        raise InputError(f"{where}: is empty, expected the names of the actions")
    if len(names) < MIN_ACTIONS:
        raise InputError(f"{where}: {len(names)} action, fewer than imbue allows ({MIN_ACTIONS})")
    for k, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise InputError(f"{where}[{k}]: expected an action's name, found {quoted(name)}")
        require_name(name, f"{where}[{k}]")
    return tuple(names)


def numbered_action_names(evaluation, path):
    """("action 0", "action 1", ...), as many as evaluation.json's first agent's prior has: for a run whose files
    name no actions, of a kind that has no names of its own."""
    agents = require_agents(require_key(evaluation, "agents", path), f"{path}: agents")
    where = f"{path}: agents[0].prior"
    prior = require_list(require_key(agents[0], "prior", f"{path}: agents[0]"), where, most=MAX_ACTIONS)
    if len(prior) < MIN_ACTIONS:
        raise InputError(f"{where}: {len(prior)} entries, fewer actions than imbue allows ({MIN_ACTIONS})")
    return tuple(f"action {k}" for k in range(len(prior)))


def resolve_action_names(evaluation, summary, metrics, evaluation_path, summary_path, metrics_path, fallback):
    """(action names, the file they come from): evaluation.json's, else summary.json's, else metrics.csv's
    mean-action columns, else `fallback` (the kind's own, for run directories from before runs named their
    actions; None where the kind has none), else numbered ones where evaluation.json is there, else None.

    `evaluation` is evaluation.json as a JSON object, or None where there is none. Where several files name the
    actions they must agree, or they are not from the same run.
    """
    evaluation = {} if evaluation is None else evaluation
    named = [(parse_action_names(obj["action_names"], f"{path}: action_names"), path)
             for obj, path in ((evaluation, evaluation_path), (summary, summary_path)) if "action_names" in obj]
    for other, other_path in named[1:]:
        if other != named[0][0]:
            raise InputError(f"{named[0][1]}: action_names {list(named[0][0])} but {other_path} has {list(other)}: "
                             f"are they from the same run?")
    columns = metrics["action_columns"]
    if named:
        names, source = named[0]
    elif columns:
        names, source = columns, metrics_path
    else:
        names, source = fallback, None
    if names is None and evaluation:
        names = numbered_action_names(evaluation, evaluation_path)
    if columns and len(columns) != len(names):
        raise InputError(f"{metrics_path} line 1: {len(columns)} {MEAN_ACTION_COLUMN_PREFIX}* columns, but "
                         f"{source} names {len(names)} actions: are they from the same run?")
    return names, source


def check_same_environment(evaluation_env, summary, evaluation_path, summary_path):
    """evaluation.json's "env" (None where absent) and summary.json's, where both name one, are the same."""
    if isinstance(summary.get("env"), str) and evaluation_env is not None and summary["env"] != evaluation_env:
        raise InputError(f"{evaluation_path}: env \"{evaluation_env}\" but {summary_path} has "
                         f"\"{summary['env']}\": are they from the same run?")


def load_summary(path):
    """summary.json only adds titles, so a run without one still plots."""
    if not os.path.exists(path):
        return {}
    return check_summary(load_json_object(path, "written by 'imbue train'"), path)


# summary.json's keys that the titles show, besides "name": shown where they are strings or integers (older
# summaries may hold other things there), so those must be short names or integers in range.
SUMMARY_NAMES = ("observation", "env")
SUMMARY_INTEGERS = {"seed": MAX_SEED, "iterations": MAX_ITERATIONS}


def check_summary(summary, path):
    """The summary, once every key a title shows is a short name or an integer in range."""
    if "name" in summary:  # shown whatever it is
        require_name(summary["name"], f"{path}: name")
    for key in SUMMARY_NAMES:
        if isinstance(summary.get(key), str):
            require_name(summary[key], f"{path}: {key}")
    for key, high in SUMMARY_INTEGERS.items():
        optional_integer(summary, key, path, 0, high)
    return summary


def check_same_agent_count(evaluation, episodes, evaluation_path, episodes_path):
    # Files from two different runs would silently mislabel every panel.
    if len(evaluation["agents"]) != len(episodes[0]["agents"]):
        raise InputError(f"{evaluation_path}: describes {len(evaluation['agents'])} agent(s) but "
                         f"{episodes_path} has {len(episodes[0]['agents'])}: are they from the same run?")

