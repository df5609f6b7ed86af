"""Plug-ins of the second adversarial pass, each the example constant-velocity filter with one fault, loaded by
``module:attribute`` (``tests.data.adversarial.plugins:MemberRaises``)."""

from examples.cv_filter import ConstantVelocityKF


class MemberRaises(ConstantVelocityKF):
    """Reading its P raises (a property that fails)."""

    @property
    def P(self):
        raise RuntimeError("no P yet")

    @P.setter
    def P(self, value):
        pass


class MessageRaises(ConstantVelocityKF):
    """Its predict raises an exception whose own __str__ raises."""

    class Unprintable(Exception):
        def __str__(self):
            raise RuntimeError("cannot print myself")

    def predict(self, u):
        raise self.Unprintable()
