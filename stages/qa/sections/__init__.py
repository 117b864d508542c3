"""The sections of the QA report, in page order; each module's ``build(report)`` makes one."""
from stages.qa.sections import (checks, counts, dreamer, examples, flywheel, graphs, instructions, models, panoramas,
                                partition, realism, timing, trajectories, twins, validation)

SECTIONS = [checks.build, counts.build, twins.build, realism.build, graphs.build, partition.build, panoramas.build, dreamer.build,
            models.build, instructions.build, examples.build, trajectories.build, flywheel.build, validation.build, timing.build]
