"""gymnasium 0.29.1's Swimmer-v4 on MuJoCo 3 (``overrides.env=gym___Swimmer-v4``).

Its ``swimmer.xml`` sets ``<option collision="predefined">``, an attribute MuJoCo 3.0 removed, so
on any mujoco this package supports (>= 3.2) ``gymnasium.make("Swimmer-v4")`` fails with "XML
Error: Schema violation: unrecognized attribute: 'collision'". mujoco < 3 has no wheels for
Python 3.12, so pinning it is no fix. :class:`SwimmerV4` loads the same model migrated as
MuJoCo 3.0's changelog says: "predefined" (only explicit ``<pair>`` contacts; swimmer.xml has
none) becomes ``contype="0" conaffinity="0"`` on every geom (under mujoco 2.3.7 the two models
give bit-identical trajectories). The plugin registers it as ``mbrl_symbolic/Swimmer-v4`` with
gymnasium's spec, and ``make_env`` builds it for ``gym___Swimmer-v4``.
"""
import xml.etree.ElementTree as ElementTree

import mujoco
from gymnasium.envs.mujoco.swimmer_v4 import SwimmerEnv


def migrate_predefined_collision(xml: str) -> str:
    """An MJCF model text with ``<option collision="predefined">`` rewritten for MuJoCo >= 3.

    Only models without ``<contact><pair>`` elements are handled: with pairs, the migration keeps
    them, and they then collide as before; without pairs, nothing collides, as before.

    Args:
        xml (str): the model's MJCF text.

    Returns:
        str: the migrated MJCF text (unchanged if the model has no ``collision`` option).
    """
    root = ElementTree.fromstring(xml)
    option = root.find("option")
    if option is None or option.attrib.pop("collision", "all") != "predefined":
        return xml
    for geom in root.iter("geom"):  # <default><geom> included
        geom.attrib.pop("contype", None)
        geom.attrib.pop("conaffinity", None)
    default = root.find("default")
    if default is None:
        default = ElementTree.SubElement(root, "default")
    geom = default.find("geom")
    if geom is None:
        geom = ElementTree.SubElement(default, "geom")
    geom.set("contype", "0")
    geom.set("conaffinity", "0")
    return ElementTree.tostring(root, encoding="unicode")


class SwimmerV4(SwimmerEnv):
    """gymnasium 0.29.1's ``SwimmerEnv`` (v4; same arguments, spaces, reward and dynamics)
    whose model file is migrated by :func:`migrate_predefined_collision` when it is loaded."""

    def _initialize_simulation(self):
        # gymnasium's loader, reading the migrated text instead of the file (the swimmer has no
        # mesh or include files, whose paths would be relative to the file).
        with open(self.fullpath, encoding="utf-8") as file:
            model = mujoco.MjModel.from_xml_string(migrate_predefined_collision(file.read()))
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height
        return model, mujoco.MjData(model)
