"""A pure-pursuit planner written the f1tenth_gym way (its examples/waypoint_follow.py
shape): waypoints from a CSV, ``gym.make``, ``reset(poses)``, a 4-tuple ``step``.

Nothing of sbamp_twin is imported: only the make line names the twin's environment id.
Run: python f1tenth_pure_pursuit.py MAP_WITHOUT_YAML WAYPOINTS.csv [SPEED]
"""

import sys

import gymnasium as gym
import numpy as np

WHEELBASE = 0.3302
LOOKAHEAD = 0.9


def plan(x, y, theta, waypoints, speed):
    """Steer toward the first waypoint LOOKAHEAD ahead of the nearest one."""
    pos = np.array([x, y])
    nearest = int(np.argmin(np.linalg.norm(waypoints - pos, axis=1)))
    n = len(waypoints)
    target = waypoints[nearest]
    for k in range(n):
        target = waypoints[(nearest + k) % n]
        if np.linalg.norm(target - pos) >= LOOKAHEAD:
            break
    dx, dy = target - pos
    lateral = -np.sin(theta) * dx + np.cos(theta) * dy  # target in the car's frame
    curvature = 2.0 * lateral / max(dx * dx + dy * dy, 1e-9)
    return speed, float(np.arctan(WHEELBASE * curvature))


def main(map_path, waypoints_csv, speed=1.5):
    waypoints = np.loadtxt(waypoints_csv, delimiter=",", comments="#")[:, :2]
    heading = np.arctan2(*(waypoints[1] - waypoints[0])[::-1])
    env = gym.make("sbamp_twin.envs:f110-v0", map=map_path, map_ext=".pgm", num_agents=1,
                   timestep=0.01)
    obs, step_reward, done, _ = env.reset(
        np.array([[waypoints[0, 0], waypoints[0, 1], heading]]))
    laptime = 0.0
    while not done:
        speed_cmd, steer = plan(obs["poses_x"][0], obs["poses_y"][0], obs["poses_theta"][0],
                                waypoints, speed)
        obs, step_reward, done, _ = env.step(np.array([[steer, speed_cmd]]))
        laptime += step_reward
    print(f"laps {int(obs['lap_counts'][0])} collisions {int(obs['collisions'][0])} "
          f"lap_time {obs['lap_times'][0]:.2f} sim_time {laptime:.2f}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], *(float(a) for a in sys.argv[3:4]))
