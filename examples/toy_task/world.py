"""Intercept: a 2-D toy world where success needs anticipation.

Two balls, red and blue, fly and bounce off the walls of the unit square faster than the agent
moves. The instruction names one ("catch the red ball"); the episode succeeds when the agent
comes within CATCH of that ball before the step budget runs out. Chasing where the ball is loses
(it is faster); heading to where it will be wins: the scripted expert predicts the ball's
bouncing path and steers to the earliest point it can reach in time.

Observation: a SIDE x SIDE RGB frame (the two balls, the agent as a white square) and the
agent's position; action: a velocity in [-1, 1]^2, scaled by AGENT_SPEED per step."""
import numpy as np

SIDE = 64            # rendered frame, pixels
AGENT_SPEED = 0.035  # per step, per unit of action
BALL_SPEED = (0.045, 0.06)  # faster than the agent: chasing loses
CATCH = 0.035        # success distance
BUDGET = 26          # steps per episode
# With these, over 1000 episodes (seeds 10^6 ..): the expert 99.7 %, chasing the ball's current
# position 27.8 %, random actions 9.4 % (python3 evaluate.py --baselines --episodes 1000).
COLORS = {"red": (230, 40, 40), "blue": (40, 90, 240)}
INSTRUCTIONS = {c: f"catch the {c} ball" for c in COLORS}


def bounce(p, v):
    """One step of a ball: move, reflect off the walls of [0, 1]^2."""
    p = p + v
    v = v.copy()
    for i in range(2):
        if p[i] < 0:
            p[i], v[i] = -p[i], -v[i]
        elif p[i] > 1:
            p[i], v[i] = 2 - p[i], -v[i]
    return p, v


class World:
    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.target = ["red", "blue"][int(rng.integers(2))]
        self.agent = rng.uniform(0.2, 0.8, 2)
        self.balls = {}
        for c in COLORS:
            ang = rng.uniform(0, 2 * np.pi)
            speed = rng.uniform(*BALL_SPEED)
            self.balls[c] = [rng.uniform(0.1, 0.9, 2), speed * np.array([np.cos(ang), np.sin(ang)])]
        self.t = 0
        self.done = False
        self.success = False

    @property
    def instruction(self):
        return INSTRUCTIONS[self.target]

    def state(self):
        return self.agent.astype(np.float32)

    def render(self):
        img = np.full((SIDE, SIDE, 3), 20, np.uint8)
        yy, xx = np.mgrid[0:SIDE, 0:SIDE]
        for c, (p, _) in self.balls.items():
            cx, cy = p * (SIDE - 1)
            img[(xx - cx) ** 2 + (yy - cy) ** 2 <= 9] = COLORS[c]
        ax, ay = (self.agent * (SIDE - 1)).round().astype(int)
        img[max(0, ay - 2):ay + 3, max(0, ax - 2):ax + 3] = 255
        return img

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64)[:2], -1, 1)
        self.agent = np.clip(self.agent + AGENT_SPEED * a, 0, 1)
        for c in self.balls:
            self.balls[c] = list(bounce(*self.balls[c]))
        self.t += 1
        if np.linalg.norm(self.agent - self.balls[self.target][0]) <= CATCH:
            self.done, self.success = True, True
        elif self.t >= BUDGET:
            self.done = True
        return self.success


def expert_action(world):
    """Steer to the earliest point of the target's predicted path the agent can reach in time."""
    p, v = world.balls[world.target]
    p, v = p.copy(), v.copy()
    for k in range(1, BUDGET + 1):
        p, v = bounce(p, v)
        if np.linalg.norm(p - world.agent) <= k * AGENT_SPEED + CATCH * 0.5:
            break
    d = p - world.agent
    n = np.linalg.norm(d)
    return (d / n if n > 1e-9 else np.zeros(2)).astype(np.float32)


def chase_action(world):
    """Head where the target is now (what a policy without foresight does)."""
    d = world.balls[world.target][0] - world.agent
    n = np.linalg.norm(d)
    return (d / n if n > 1e-9 else np.zeros(2)).astype(np.float32)


def random_action(world, rng):
    return rng.uniform(-1, 1, 2).astype(np.float32)


def run(seed, policy):
    """One episode with policy(world) -> action; returns success."""
    w = World(seed)
    while not w.done:
        w.step(policy(w))
    return w.success
