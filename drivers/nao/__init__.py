"""The real-robot driver: a NAO V6 over libqi (``--driver nao``), and its emulator.

- :mod:`proprio.drivers.nao.driver`: :class:`~proprio.drivers.nao.driver.NaoDriver`, the
  Driver contract over ALMotion / ALMemory;
- :mod:`proprio.drivers.nao.shoes`: the interface of the external force-sensing-shoe source;
- :mod:`proprio.drivers.nao.emulator`: the simulator served as NAOqi services, for tests and for
  trying a setup without a robot (``proprio naoqi-emulator``).

Nothing is imported here, so that importing ``proprio.drivers.nao`` needs neither libqi nor MuJoCo.
"""

__all__: list[str] = []
