"""`lerobot-hyper-zoo`: builds the policy zoos Gen-HypRL learns from (behaviour cloning on demos,
stable-baselines3 SAC on the simulator's state), measures every saved policy and records its own rollouts.

A tool beside the env plugins: it trains in the simulators and imports stable-baselines3 (`[rl]` extra). The
gen_hyprl policy reads what it writes (`lerobot_policy_hyper.gen_hyprl.zoo.format`) and imports nothing from
here.
"""
