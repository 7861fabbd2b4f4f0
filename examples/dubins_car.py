"""Your own model: a Dubins car, x' = s cos(theta), y' = s sin(theta), theta' = omega."""
import numpy as np
from robodyn_ros.core import Model, rollout, stack_like

car = Model('dubins', ('x', 'y', 'theta'), ('m', 'm', 'rad'), ('omega',), ('rad/s',),
            param_defaults={'speed': 1.0}, param_domains={'speed': (0.0, np.inf)},
            f=lambda x, u, p: stack_like(x, p['speed'] * np.cos(x[..., 2]),
                                         p['speed'] * np.sin(x[..., 2]), u[..., 0]))
states = rollout(car, np.zeros(3), np.full((100, 1), 0.5), 0.1)  # 10 s on a circle of 2 m
print(states[-1])  # (2 sin 5, 2 (1 - cos 5), 5) [m, m, rad]
