"""The work of the pipeline, one module or package per stage, in pipeline order.

Each entry names the stage, its config section and where its class and config model live.
The pipeline imports them lazily so that ``envdream stages`` can say which are not built.
"""
from __future__ import annotations

# (stage name, config section, "module:StageClass", "module:ConfigClass")
REGISTRY: list[tuple[str, str, str, str]] = [
    ("world", "world", "stages.world.stage:WorldStage", "stages.world.stage:WorldConfig"),
    ("partition", "partition", "stages.partition.stage:PartitionStage", "stages.partition.stage:PartitionConfig"),
    ("train-clip", "clip", "stages.clip.stage:TrainClipStage", "stages.clip.stage:ClipConfig"),
    ("train-speaker", "speaker", "stages.speaker.stage:TrainSpeakerStage", "stages.speaker.stage:SpeakerConfig"),
    ("train-dreamer", "dreamer", "stages.dreamer.stage:TrainDreamerStage", "stages.dreamer.stage:DreamerConfig"),
    ("dream", "dream", "stages.dreamer.stage:DreamStage", "stages.dreamer.stage:DreamConfig"),
    ("sample", "sample", "stages.sample.stage:SampleStage", "stages.sample.stage:SampleConfig"),
    ("features", "features", "stages.features.stage:FeaturesStage", "stages.features.stage:FeaturesConfig"),
    ("caption", "caption", "stages.caption.stage:CaptionStage", "stages.caption.stage:CaptionConfig"),
    ("filter", "filter", "stages.filter.stage:FilterStage", "stages.filter.stage:FilterConfig"),
    ("export", "export", "stages.export.stage:ExportStage", "stages.export.stage:ExportConfig"),
    ("views", "views", "stages.views.stage:ViewsStage", "stages.views.stage:ViewsConfig"),
    ("truth", "truth", "stages.truth.stage:TruthStage", "stages.truth.stage:TruthConfig"),
    ("validate", "validation", "stages.validate.stage:ValidateStage", "stages.validate.stage:ValidateConfig"),
    ("qa", "qa", "stages.qa.stage:QAStage", "stages.qa.stage:QAConfig"),
]
OPT_IN = frozenset({"views", "truth", "validate"})
"""Stages a run without ``--stages`` leaves out: ``validate`` trains agents for tens of minutes,
``views`` cuts the depth and instance panoramas only some of them read (``make validate``
runs both, then ``qa`` again for its report section) and ``truth`` renders the dreamt houses'
ground truth for validation's S+T control only."""
