"""The closed loop's wing: the runner, the compiled loop and its data, the control step, the
continuous-time closed loop, the isolated controller's session, and a run's outcome."""
