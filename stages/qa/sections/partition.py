"""The partition into key nodes and rooms, against the houses' true rooms."""
from __future__ import annotations

from stages.export.trainer_files import viewpoint_rooms
from stages.qa import metrics as m
from stages.qa.builder import GROUPS, Report, group_of, section, table


def build(r: Report) -> dict:
    d = r.data
    per_group: dict[str, list] = {g: [] for g in GROUPS}
    for s in d.scans:
        if s in d.rooms:
            per_group[group_of(d.split[s])].append((d.rooms[s], viewpoint_rooms(d.houses.get(s, {}))))
    stats = {g: m.partition_statistics(per_group[g]) for g in GROUPS}
    r.metrics["partition"] = stats
    if not any(per_group.values()):
        return section("partition", "Partition", absent="No rooms/<scan>.json (the partition stage has not run).")
    keys = [("houses", "houses"), ("key_node_fraction", "key-node fraction (KED: 0.10)"), ("rooms_per_house", "rooms per house"),
            ("viewpoints_per_room", "viewpoints per room"), ("purity", "purity vs ground-truth rooms"),
            ("adjusted_rand_index", "adjusted Rand index vs ground truth"), ("houses_with_truth", "houses with ground truth")]
    rows = [[label] + [stats[g].get(k) for g in GROUPS] for k, label in keys]
    return section("partition", "Partition (key nodes and rooms)",
                   notes=["Purity: share of viewpoints whose room's majority ground-truth room is their own. "
                          "ARI: 1 for the ground truth's partition, about 0 for chance."],
                   tables=[table(["", "source", "generated"], rows)])
