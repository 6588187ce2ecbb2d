"""The HAPPO variants as methods of the experiments (:mod:`mcs.experiments.methods`): one per actor kind
of :data:`mcs.agents.train.ALGORITHMS`, each trained by :class:`mcs.agents.train.TrainingRun` and
resumable from a checkpoint (:mod:`mcs.agents.resume`), and the stored HAPPO policy (a torch file
readable with ``weights_only=True``, :func:`mcs.agents.policy.load_policy`).
"""

from __future__ import annotations

import numpy as np

from mcs.agents.happo import OLDER_SPELLINGS, per_type_key
from mcs.agents.policy import HAPPOPolicy, load_policy
from mcs.agents.resume import resume, train_with_checkpoints
from mcs.agents.train import ALGORITHMS, TrainingRun
from mcs.experiments.methods import Method, PolicyKind, Trained, register_method, register_policy_kind
from mcs.experiments.run import JobContext

POLICY_SUFFIX = ".policy.pt"
# name -> (label, short label under the bars or None, plotting style, place in the bar chart)
VARIANTS = {
    "ckan-happo": ("CKAN-HAPPO", None, dict(color="C3", marker="o"), 0),
    "cnn-happo": ("CNN-HAPPO", None, dict(color="C0", marker="s"), 1),
    "mlp-happo": ("MLP-HAPPO", None, dict(color="C2", marker="^"), 2),
    # the KAN head against a parameter-matched MLP head: a control run, not a figure method
    "cnnmatched-happo": (
        "CNN + matched MLP head",
        "CNN + matched\nMLP head",
        dict(color="C1", marker="P"),
        3,
    ),
}


def train_happo(context: JobContext) -> Trained:
    """The HAPPO run of a job (:class:`mcs.agents.train.TrainingRun`). With a checkpoint file it resumes
    from it (:func:`mcs.agents.resume.resume`, the commit checked) and saves there every
    ``checkpoint_every_s`` seconds with what the job's clock has spent (the entry ``spent``), so a
    resumed job's record counts its earlier sittings and says how many episodes they trained."""
    job, spec, clock, checkpoint = context.job, context.spec, context.clock, context.checkpoint
    run = TrainingRun(
        job.method,
        context.cfg,
        episodes=spec.episodes,
        seed=job.seed,
        num_envs=spec.num_envs,
        **dict(job.trainer),
    )
    resumed = None
    saved = resume(run, checkpoint, context.commit) if checkpoint is not None else None
    if saved is not None:
        resumed = run.trainer.episodes_done
        spent = saved.get("spent") or {}
        clock.earlier = {key: float(spent.get(key, 0.0)) for key in clock.earlier}
    train_with_checkpoints(
        run,
        checkpoint,
        commit=context.commit,
        every_s=context.checkpoint_every_s,
        extra=lambda: {"spent": clock.spent()},
    )
    result = run.result()
    curves = {k: np.asarray(v) for k, v in result.curves.items()}
    return Trained(result.policy, curves, result.config.to_dict(), resumed)


def older_spellings(trainer: dict) -> dict:
    """HAPPO overrides with each per-type setting that has an older flat name
    (``per_type.uav.actor_lr`` -> ``actor_lr_uavs``, :data:`mcs.agents.happo.OLDER_SPELLINGS
    <mcs.agents.happo.config.OLDER_SPELLINGS>`) under that name, the one the jobs of the committed records
    carry: one training, one job name, whichever spelling asked for it."""
    flat = {spelled: name for name, spelled in OLDER_SPELLINGS.items()}
    out, given = {}, {}
    for key, value in trainer.items():
        name = flat.get(per_type_key(key), key)
        if name in out:
            raise ValueError(f"Job.trainer: {given[name]} and {key} both set {name}; give one of them")
        out[name], given[name] = value, key
    return out


def _store(policy: HAPPOPolicy, out_dir, name: str) -> dict:
    file = name + POLICY_SUFFIX
    policy.save(out_dir / file)
    return {"file": file, "parameters": policy.num_parameters()}


register_policy_kind(
    PolicyKind(
        "happo",
        HAPPOPolicy,
        _store,
        suffix=POLICY_SUFFIX,
        load=lambda entry, cfg, out_dir, load_source: load_policy(out_dir / entry["file"]),
    )
)
for _name, (_label, _short, _style, _order) in VARIANTS.items():
    if _name not in ALGORITHMS:
        raise ValueError(f"{_name!r} is not an actor kind of mcs.agents.train.ALGORITHMS")
    register_method(
        Method(
            _name,
            _label,
            _style,
            short_label=_short,
            train=train_happo,
            seeded=True,
            overrides=True,
            spell_overrides=older_spellings,
            order=_order,
        )
    )
