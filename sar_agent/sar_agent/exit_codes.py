"""How ``agent_node`` ends: its exit codes, what each means, and which failures only its user can cure.

0 once its episodes are done, 130 when interrupted (the last checkpoint stays valid), 1 on a failure a
restart may cure (a supervisor restarts it: it resumes), 2 on one only its user can cure (a bad
parameter, a full disk).
"""

from __future__ import annotations

from sar_agent.atomic import WriteError
from sar_agent.recording import RecordingFailed
from sar_agent.ros_env import GraphConflict
from sar_agent.trainer import RunFolderBusy

EXIT_DONE, EXIT_FAILED, EXIT_NEEDS_USER, EXIT_INTERRUPTED = 0, 1, 2, 130
# Failures a restart cannot cure: a parameter or checkpoint that does not fit, a file that cannot
# be written, another graph on the ROS domain, another process running the same mode in the run folder.
NEEDS_USER = (ValueError, FileNotFoundError, WriteError, RecordingFailed, GraphConflict, RunFolderBusy)
EXIT_CODES = {EXIT_DONE: "its episodes are done", EXIT_FAILED: "failed; started again, it resumes",
              EXIT_NEEDS_USER: "a bad parameter or a file it cannot write: restarting will not help",
              EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM); started again, it resumes"}


def failure_code(error: BaseException) -> int:
    """The exit code of a run that failed with ``error``: whether starting it again can help."""
    return EXIT_NEEDS_USER if isinstance(error, NEEDS_USER) else EXIT_FAILED
