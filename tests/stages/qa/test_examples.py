"""The QA report's path summaries, which a reader checks generated instructions against."""
import math

from stages.qa.sections.examples import path_summary


def test_path_summary_on_a_hand_made_house():
    # Along +y (heading 0) from the kitchen, a right turn into the hallway (heading 90 degrees).
    house = {
        "rooms": [{"id": 0, "type": "kitchen"}, {"id": 1, "type": "hallway"}],
        "viewpoints": [{"id": "a", "room": 0, "doorway": -1, "position": [0, 0, 1.5]},
                       {"id": "b", "room": 0, "doorway": 0, "position": [0, 2, 1.5]},
                       {"id": "c", "room": 1, "doorway": -1, "position": [2, 2, 1.5]},
                       {"id": "d", "room": 1, "doorway": -1, "position": [4, 2, 1.5]}],
        "objects": [{"category": "coffee_table", "room": 1, "center": [4.5, 2.5, 0.4]},
                    {"category": "bed", "room": 0, "center": [4.5, 2.5, 0.4]}],
    }
    s = path_summary(house, ["a", "b", "c", "d"], heading=math.pi / 2)
    assert s["start"] == "left"  # facing +x, the path goes +y
    assert s["rooms"] == ["kitchen", "doorway", "hallway"]
    assert s["turns"] == ["right at 2"]
    assert s["near_goal"] == ["coffee table"]  # the bed is as near, but in another room
