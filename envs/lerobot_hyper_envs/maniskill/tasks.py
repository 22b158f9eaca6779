"""ManiSkill 3 tasks this plugin knows: their language instructions and, where ManiSkill has one, the
motion-planning solution the recorder uses.

The tabletop tasks' assets ship in the `mani-skill` wheel. The SIMPLER Bridge scenes (WidowX digital twins)
download their assets at run time (`bridge_v2_real2sim`, the widowx250s robot); where those assets are present
(`MS_ASSET_DIR`), the same plugin runs them, and their instructions are SIMPLER's.
"""

from lerobot_hyper.errors import ConfigError

INSTRUCTIONS: dict[str, str] = {
    "PickCube-v1": "pick up the red cube and move it to the green goal",
    "PushCube-v1": "push the cube to the red and white target",
    "StackCube-v1": "stack the red cube on top of the green cube",
    "PullCube-v1": "pull the cube to the red and white target",
    "PlaceSphere-v1": "place the blue sphere into the shallow bin",
    "LiftPegUpright-v1": "lift the peg upright",
    # SIMPLER (Bridge / WidowX), as SIMPLER words them
    "PutCarrotOnPlateInScene-v1": "put carrot on plate",
    "PutSpoonOnTableClothInScene-v1": "put the spoon on the towel",
    "StackGreenCubeOnYellowCubeBakedTexInScene-v1": "stack the green block on the yellow block",
    "PutEggplantInBasketScene-v1": "put eggplant into yellow basket",
}

# ManiSkill's own motion-planning solutions
# (mani_skill.examples.motionplanning.panda.solutions.<module>.solve).
SOLUTIONS: dict[str, str] = {
    "PickCube-v1": "pick_cube",
    "PushCube-v1": "push_cube",
    "StackCube-v1": "stack_cube",
    "PullCube-v1": "pull_cube",
    "PlaceSphere-v1": "place_sphere",
    "LiftPegUpright-v1": "lift_peg_upright",
}


def resolve_tasks(spec: str) -> list[str]:
    """A comma list of ManiSkill env ids -> the list, each checked against the known instructions."""
    tasks = list(dict.fromkeys(item.strip() for item in (spec or "").split(",") if item.strip()))
    unknown = [task for task in tasks if task not in INSTRUCTIONS]
    if not tasks or unknown:
        raise ConfigError(
            f"--env.task={spec!r} must be a comma list of ManiSkill env ids with a language instruction; "
            "unknown: "
            f"{unknown}. Known: {', '.join(INSTRUCTIONS)}."
        )
    return tasks
