"""The firmware's modules, as PX4 splits its firmware: the commander (commander.py), the
navigator (navigator/), the controller driver (controller.py), all stepped by the core
(core.py); the plant links (plant_link.py), the ground-station links and servers (gcs/), the
onboard logger (logger.py). No module here opens a socket of its own but the links."""
