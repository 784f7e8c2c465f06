"""rdb-scale: the rdb pipeline's units of work as Ray tasks.

The `rdb` binary plans (`rdb <command> --plan` prints each unit's content
key, upstream keys, outputs and whether it is done) and runs each unit; this
package only hands the units to Ray, in dependency order, once per key.
"""

__version__ = "0.1.0"
