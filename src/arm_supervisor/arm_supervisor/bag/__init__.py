"""Recorded runs as rosbag2 directories (docs/DESIGN.md section 2), without ROS.

A bag is a directory holding ``metadata.yaml`` (rosbag2 version 9, storage ``mcap``) and one
``<name>_0.mcap`` file: zstd-compressed chunks, one ``ros2msg`` schema per message type (the
``.msg`` text with its dependencies, as rosbag2's MCAP plugin writes it), one channel per topic
with the ``offered_qos_profiles`` and ``topic_type_hash`` metadata rosbag2 writes, and CDR
payloads stored exactly as they came off the wire.

The modules, each imported directly (this package re-exports nothing):

* :mod:`~arm_supervisor.bag.errors`: :class:`BagError` and its subclasses; messages name the file,
  the byte offset and what to do, and the command-line tools print them instead of tracebacks.
* :mod:`~arm_supervisor.bag.qos`: QoS profiles in rosbag2's metadata form, the policy names.
* :mod:`~arm_supervisor.bag.msgdefs`: message definitions (``ros2msg`` schemas) and type hashes.
* :mod:`~arm_supervisor.bag.metadata`: ``metadata.yaml`` written and read, every key checked.
* :mod:`~arm_supervisor.bag.files`: the files of a bag, read and written without trusting it.
* :mod:`~arm_supervisor.bag.writer`: :class:`BagWriter`.
* :mod:`~arm_supervisor.bag.records` and :mod:`~arm_supervisor.bag.scan`: MCAP records and
  :func:`scan_mcap`, armlab's one MCAP reader (tolerant: says where a file ends early or is damaged,
  and checks the indexes against the data).
* :mod:`~arm_supervisor.bag.reader`: :func:`load_bag` (metadata + one scan per file),
  :func:`read_messages`, :func:`deserialize_messages` (decoded by ``rosbags``), :func:`bag_topics`.
* :mod:`~arm_supervisor.bag.info`: :func:`bag_info` / :func:`format_info` (``ros2 bag info``).
* :mod:`~arm_supervisor.bag.reindex`: :func:`reindex` (``ros2 bag reindex``): every complete chunk
  is recovered, a valid MCAP and metadata.yaml are rewritten, and the report says what was lost.

Bags come from other people, so nothing in one is trusted (docs/RECORDING.md, "Bags from other
people"): every storage path must stay inside the bag directory and no symbolic link in a bag is
followed (``files.bag_member``, ``O_NOFOLLOW``); every metadata key used is type-checked; files
are written only as fresh exclusively created temp files renamed into place; the indexes of an
MCAP file are checked against its data (``ScanResult.index_problems``: read past with a warning,
rebuilt by ``reindex``). No module here imports rclpy.
"""
