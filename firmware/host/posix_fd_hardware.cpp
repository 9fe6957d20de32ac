#include "posix_fd_hardware.h"

#include <cerrno>
#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

namespace teleimpedance {

PosixFdHardware::PosixFdHardware(int fd) : fd_(fd), start_(std::chrono::steady_clock::now()) {
  const int flags = fcntl(fd_, F_GETFL, 0);
  if (flags >= 0) fcntl(fd_, F_SETFL, flags | O_NONBLOCK);
}

uint32_t PosixFdHardware::millis() {
  const auto dt = std::chrono::steady_clock::now() - start_;
  return static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::milliseconds>(dt).count());
}

bool PosixFdHardware::connect() {
  up_ = fd_ >= 0 && fcntl(fd_, F_GETFD) != -1;
  return up_;
}

int PosixFdHardware::read(uint8_t* buffer, size_t capacity) {
  if (!up_) return -1;
  const ssize_t n = ::read(fd_, buffer, capacity);
  if (n > 0) return static_cast<int>(n);
  if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return 0;
  up_ = false;  // EOF or EIO (the other end of a pty closed)
  return -1;
}

bool PosixFdHardware::write(const uint8_t* data, size_t length) {
  if (!up_) return false;
  size_t sent = 0;
  while (sent < length) {
    const ssize_t n = ::write(fd_, data + sent, length - sent);
    if (n > 0) {
      sent += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
      pollfd p{fd_, POLLOUT, 0};
      if (poll(&p, 1, 100) <= 0) return false;
      continue;
    }
    up_ = false;
    return false;
  }
  return true;
}

}  // namespace teleimpedance
