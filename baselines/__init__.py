"""dockbench.baselines: the classical landing controllers and the privileged oracle bound.

Owns the controllers behind the registry ids ``pid``, ``lqr``, ``mpc``, ``kf-lqr``,
``kf-mpc`` and ``oracle-mpc`` and what they are built from:

========================  ================================================================
``pid``                   PID on the altimeter, tracking the descent reference
``lqr``                   python-control ``dlqr`` gain + steady-state kinematic observer
``mpc``                   OSQP landing QP (``qp``), the deck held still over the horizon
``kf_controllers``        ``kf-lqr`` / ``kf-mpc``: the above on the Kalman deck predictor
``oracle``                CasADi/ipopt free-time plan + the landing QP, exact deck (privileged)
``kalman``                ``KalmanDeckPredictor``: filterpy, oscillator-bank deck, forecasts
``observers``             the steady-state joint observer and the DARE gain
``qp``                    the sparse landing QP, OSQP settings, solver fallback
``models``                nominal UAV and deck models, exact discretization, latency bridge,
                          the descent reference as a trajectory and as a velocity field
``batched``               row-independent arithmetic for ``act_batch`` of pid, lqr, kf-lqr
``options``               keyword-option validation (ConfigError naming field and range)
========================  ================================================================

Does not own the Controller protocol, the simulation or the registry (``dockbench``).
Heavy libraries (python-control, CasADi) are imported only when a controller is built.
"""
