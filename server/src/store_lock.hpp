// A file store is one server's: the locks a SQLite store takes at open,
// released by the kernel when the holder exits, however it exits. Both
// are flock(): they do not interact with SQLite's own (POSIX) locks.
#pragma once

#include <string>

namespace impactsim::server {

// flock(LOCK_EX) on REAL.lock, `real_path` the database's own name with
// every symbolic link resolved. The file holds the holder's pid, for the
// message of the server that is refused; `path`, the name this server was
// given, is the message's. The descriptor, or -1 with `error`.
int lock_store(const std::string& path, const std::string& real_path, std::string& error);

// The same lock on the database file itself, so that a hard link to a
// store another server holds under its own name is refused as well. Its
// descriptor must stay open until SQLite has closed the file: closing one
// would drop SQLite's POSIX locks on it. A file this process may not write
// is locked read-only (SQLite's open then says that it is read-only).
int lock_database_file(const std::string& path, std::string& error);

}  // namespace impactsim::server
