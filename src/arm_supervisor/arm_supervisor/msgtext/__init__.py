"""Messages as text and text as messages, the ROS-free half of the ``ros2`` front-end's verbs.

What rosidl_runtime_py does for ros2cli (it is on no registry here), from the message classes'
own ``get_fields_and_field_types()`` and ``SLOT_TYPES``. The modules, each imported directly (this
package re-exports nothing, like :mod:`arm_supervisor.bag`):

* :mod:`~arm_supervisor.msgtext.layout`: :func:`message_to_ordereddict`, :func:`message_to_yaml`,
  :func:`message_to_csv` — the layouts of ``ros2 topic echo`` (block or ``--flow-style`` YAML,
  ``--csv``), with ros2cli's truncation, ``--no-arr`` (``<array type: double[4]>``,
  ``<sequence type: double, length: 7>``) and ``--no-str`` (``<string length: <5>>``) forms.
* :mod:`~arm_supervisor.msgtext.fill`: :func:`set_message_fields` — fill a message from
  ``yaml.safe_load``-ed text (``topic pub``, ``service call``), checked: an unknown field, a wrong
  type, a fixed array of the wrong length, NaN or infinity, or an integer out of range raises
  :class:`MessageValueError` naming the field path. ``header: auto`` and a
  ``builtin_interfaces/Time`` given as ``now`` are stamped at publish time, as ros2cli does.
* :mod:`~arm_supervisor.msgtext.filter`: :func:`compile_filter` — ``--filter EXPR`` with ``m``
  bound to the message, evaluated only after an ``ast`` whitelist (attribute access, indexing,
  comparison, boolean logic, arithmetic, a few builtins such as ``len``); never a plain ``eval``.
* :mod:`~arm_supervisor.msgtext.hz`: :class:`HzStats` — ``ros2 topic hz``'s rate statistics over a
  window of arrival times.

No module here imports rclpy.
"""
