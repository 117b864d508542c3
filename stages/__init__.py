"""The work of the pipeline, one module or package per stage, in pipeline order.

Each entry names the stage, its config section and where its class and config model live.
The pipeline imports them lazily so that ``envdream stages`` can say which are not built.
"""
from __future__ import annotations

# (stage name, config section, "module:StageClass", "module:ConfigClass")
REGISTRY: list[tuple[str, str, str, str]] = [
    ("world", "world", "stages.world:WorldStage", "stages.world:WorldConfig"),
    ("partition", "partition", "stages.partition:PartitionStage", "stages.partition:PartitionConfig"),
    ("train-clip", "clip", "stages.clip:TrainClipStage", "stages.clip:ClipConfig"),
    ("train-speaker", "speaker", "stages.speaker:TrainSpeakerStage", "stages.speaker:SpeakerConfig"),
    ("train-dreamer", "dreamer", "stages.dreamer:TrainDreamerStage", "stages.dreamer:DreamerConfig"),
    ("dream", "dream", "stages.dreamer:DreamStage", "stages.dreamer:DreamConfig"),
    ("sample", "sample", "stages.sample:SampleStage", "stages.sample:SampleConfig"),
    ("caption", "caption", "stages.caption:CaptionStage", "stages.caption:CaptionConfig"),
    ("features", "features", "stages.features:FeaturesStage", "stages.features:FeaturesConfig"),
    ("filter", "flywheel", "stages.flywheel:FilterStage", "stages.flywheel:FlywheelConfig"),
    ("export", "export", "stages.export:ExportStage", "stages.export:ExportConfig"),
    ("views", "views", "stages.views:ViewsStage", "stages.views:ViewsConfig"),
    ("validate", "validation", "stages.validate.stage:ValidateStage", "stages.validate.stage:ValidationConfig"),
    ("qa", "qa", "stages.qa:QAStage", "stages.qa:QAConfig"),
]
OPT_IN = frozenset({"views", "validate"})
"""Stages a run without ``--stages`` leaves out: ``validate`` trains agents for tens of minutes
and ``views`` cuts the depth and instance panoramas only some of them read (``make validate``
runs both, then ``qa`` again for its report section)."""
