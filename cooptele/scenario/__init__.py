"""Mission geometry: obstacles, team sphere covers, clearance and line of sight."""

from cooptele.scenario.collision import Clearance as Clearance
from cooptele.scenario.collision import Environment as Environment
from cooptele.scenario.collision import box_sdf as box_sdf
from cooptele.scenario.collision import clearance as clearance
from cooptele.scenario.collision import collided as collided
from cooptele.scenario.collision import ground_sdf as ground_sdf
from cooptele.scenario.collision import line_of_sight as line_of_sight
from cooptele.scenario.collision import rigid_points as rigid_points
from cooptele.scenario.collision import rotor_spheres as rotor_spheres
from cooptele.scenario.collision import segment_spheres as segment_spheres
