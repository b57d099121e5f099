"""Intercept: a 2-D toy world where success needs anticipation.

Two balls, red and blue, circle the centre of the unit square faster than the agent moves: the
red one counter-clockwise, the blue one clockwise (in image coordinates), each on an orbit of its
own radius at the same speed along it. The instruction names one ("catch the red ball"); the
episode succeeds when the agent comes within CATCH of that ball before the step budget runs
out. Chasing where the ball is loses (it is faster, and a chaser trails behind it); heading to
where it will be wins: the scripted expert predicts the ball's orbit and steers to the earliest
point of it that it can reach in time. A policy must learn those dynamics from the
demonstrations: where a ball of each colour at each place will be some steps later.

(An earlier version bounced the balls off the walls in random directions. A policy must then read
each ball's velocity from the pixels, and the `toy` model did not learn that within the study's
budget: see the README's "A task to try it on".)

Observation: a SIDE x SIDE RGB frame (the two balls with a fading trail, their positions 2 and 4
steps back, as a long exposure shows; the agent as a white square) and the agent's position;
action: a velocity in [-1, 1]^2, scaled by AGENT_SPEED per step."""
import numpy as np

SIDE = 64            # rendered frame, pixels
BALL_PX = 6          # rendered radius of a ball, pixels (larger than the physics: a 3-px ball
AGENT_PX = 3         # is a speck in a ViT patch, and a tiny model learns to find it slowly)
TRAIL = 4            # steps of trail kept (drawn: 2 and 4 back)
AGENT_SPEED = 0.035  # per step, per unit of action
AGENT_START = 0.2    # the agent starts within this of the centre, on each axis (inside the orbits)
BALL_SPEED = 0.06    # along the orbit, per step: faster than the agent, so chasing loses
ORBIT = (0.25, 0.45)  # orbit radii
SPIN = {"red": 1.0, "blue": -1.0}
CATCH = 0.045        # success distance (the agent's centre within it of the ball's)
BUDGET = 26          # steps per episode
# With these, over 1000 episodes (seeds 10^6 ..): the expert 100 %, chasing the ball's current
# position 0.6 %, random actions 6.9 % (python3 evaluate.py --baselines --episodes 1000).
CENTER = np.array([0.5, 0.5])
COLORS = {"red": (230, 40, 40), "blue": (40, 90, 240)}
INSTRUCTIONS = {c: f"catch the {c} ball" for c in COLORS}


def orbit_position(radius, angle):
    return CENTER + radius * np.array([np.cos(angle), np.sin(angle)])


class World:
    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.target = ["red", "blue"][int(rng.integers(2))]
        self.agent = CENTER + rng.uniform(-AGENT_START, AGENT_START, 2)
        self.orbits = {c: [rng.uniform(*ORBIT), rng.uniform(0, 2 * np.pi)] for c in COLORS}
        self.t = 0
        self.done = False
        self.success = False

    def position(self, color, ahead=0):
        """Where the ball of that colour is `ahead` steps from now (negative: was)."""
        radius, angle = self.orbits[color]
        return orbit_position(radius, angle + SPIN[color] * ahead * BALL_SPEED / radius)

    @property
    def instruction(self):
        return INSTRUCTIONS[self.target]

    def state(self):
        return self.agent.astype(np.float32)

    def render(self):
        img = np.full((SIDE, SIDE, 3), 20, np.uint8)
        yy, xx = np.mgrid[0:SIDE, 0:SIDE]
        for c in COLORS:
            for back, r, shade in ((TRAIL, BALL_PX - 3, 0.3), (TRAIL // 2, BALL_PX - 2, 0.55),
                                   (0, BALL_PX, 1.0)):
                cx, cy = self.position(c, -back) * (SIDE - 1)
                img[(xx - cx) ** 2 + (yy - cy) ** 2 <= r ** 2] = (np.array(COLORS[c]) * shade).astype(np.uint8)
        ax, ay = (self.agent * (SIDE - 1)).round().astype(int)
        img[max(0, ay - AGENT_PX):ay + AGENT_PX + 1, max(0, ax - AGENT_PX):ax + AGENT_PX + 1] = 255
        return img

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64)[:2], -1, 1)
        self.agent = np.clip(self.agent + AGENT_SPEED * a, 0, 1)
        for c, orbit in self.orbits.items():
            orbit[1] += SPIN[c] * BALL_SPEED / orbit[0]
        self.t += 1
        if np.linalg.norm(self.agent - self.position(self.target)) <= CATCH:
            self.done, self.success = True, True
        elif self.t >= BUDGET:
            self.done = True
        return self.success


def heading(world, point):
    d = point - world.agent
    n = np.linalg.norm(d)
    return (d / n if n > 1e-9 else np.zeros(2)).astype(np.float32)


def expert_action(world):
    """Steer to the earliest point of the target's orbit the agent can reach in time."""
    for k in range(1, BUDGET + 1):
        p = world.position(world.target, k)
        if np.linalg.norm(p - world.agent) <= k * AGENT_SPEED + CATCH * 0.5:
            break
    return heading(world, p)


def chase_action(world):
    """Head where the target is now (what a policy without foresight does)."""
    return heading(world, world.position(world.target))


def random_action(world, rng):
    return rng.uniform(-1, 1, 2).astype(np.float32)


def run(seed, policy):
    """One episode with policy(world) -> action; returns success."""
    w = World(seed)
    while not w.done:
        w.step(policy(w))
    return w.success
