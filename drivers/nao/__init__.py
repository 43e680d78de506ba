"""The real-robot driver: a NAO V6 over libqi (``--driver nao``), and its emulator.

- :mod:`drivers.nao.driver`: :class:`~drivers.nao.driver.NaoDriver`, the Driver contract
  over ALMotion / ALMemory;
- :mod:`drivers.nao.shoes`: the interface of the external force-sensing-shoe source;
- :mod:`drivers.nao.emulator`: the simulator served as NAOqi services, for tests and for
  trying a setup without a robot (``proprio naoqi-emulator``).

Nothing is imported here, so that importing ``drivers.nao`` needs neither libqi nor MuJoCo.
"""

__all__: list[str] = []
