"""Master side: haptic device (7), feedback forces (21)-(26), surrogate operators."""

from cooptele.master.device import DeviceParams as DeviceParams
from cooptele.master.device import DeviceState as DeviceState
from cooptele.master.device import ProbeState as ProbeState
from cooptele.master.device import device_init as device_init
from cooptele.master.device import device_step as device_step
from cooptele.master.device import probe_of as probe_of
from cooptele.master.device import reference_pose as reference_pose
from cooptele.master.device import reference_rate as reference_rate
from cooptele.master.device import reference_twist as reference_twist
from cooptele.master.feedback import FeedbackParams as FeedbackParams
from cooptele.master.feedback import FeedbackTerms as FeedbackTerms
from cooptele.master.feedback import feedback_force as feedback_force
from cooptele.master.operator import Observation as Observation
from cooptele.master.operator import OperatorParams as OperatorParams
from cooptele.master.operator import OperatorPopulation as OperatorPopulation
from cooptele.master.operator import OperatorState as OperatorState
from cooptele.master.operator import camera_view as camera_view
from cooptele.master.operator import mean_subject as mean_subject
from cooptele.master.operator import operator_init as operator_init
from cooptele.master.operator import operator_step as operator_step
from cooptele.master.operator import sample_subject as sample_subject
