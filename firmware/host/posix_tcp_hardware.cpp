#include "posix_tcp_hardware.h"

#include <arpa/inet.h>
#include <cerrno>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstring>

namespace teleimpedance {

PosixTcpHardware::PosixTcpHardware(std::string host, int port, int connect_timeout_ms)
    : host_(std::move(host)),
      port_(port),
      connect_timeout_ms_(connect_timeout_ms),
      start_(std::chrono::steady_clock::now()) {}

PosixTcpHardware::~PosixTcpHardware() { disconnect(); }

uint32_t PosixTcpHardware::millis() {
  const auto dt = std::chrono::steady_clock::now() - start_;
  return static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::milliseconds>(dt).count());
}

bool PosixTcpHardware::connect() {
  disconnect();
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const std::string port = std::to_string(port_);
  if (getaddrinfo(host_.c_str(), port.c_str(), &hints, &res) != 0 || res == nullptr) return false;
  const int fd = ::socket(res->ai_family, res->ai_socktype, res->ai_protocol);
  if (fd < 0) {
    freeaddrinfo(res);
    return false;
  }
  const int flags = fcntl(fd, F_GETFL, 0);
  fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  int rc = ::connect(fd, res->ai_addr, res->ai_addrlen);
  freeaddrinfo(res);
  if (rc != 0 && errno == EINPROGRESS) {
    pollfd p{fd, POLLOUT, 0};
    rc = poll(&p, 1, connect_timeout_ms_) == 1 ? 0 : -1;
    int err = 0;
    socklen_t len = sizeof(err);
    if (rc == 0 && (getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) != 0 || err != 0)) rc = -1;
  }
  if (rc != 0) {
    ::close(fd);
    return false;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  fd_ = fd;
  return true;
}

void PosixTcpHardware::disconnect() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

int PosixTcpHardware::read(uint8_t* buffer, size_t capacity) {
  if (fd_ < 0) return -1;
  const ssize_t n = ::recv(fd_, buffer, capacity, MSG_DONTWAIT);
  if (n > 0) return static_cast<int>(n);
  if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return 0;
  disconnect();  // 0 = orderly close by the peer, or an error
  return -1;
}

bool PosixTcpHardware::write(const uint8_t* data, size_t length) {
  if (fd_ < 0) return false;
  size_t sent = 0;
  while (sent < length) {
    const ssize_t n = ::send(fd_, data + sent, length - sent, MSG_NOSIGNAL);
    if (n > 0) {
      sent += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
      pollfd p{fd_, POLLOUT, 0};
      if (poll(&p, 1, 100) <= 0) {
        disconnect();
        return false;
      }
      continue;
    }
    disconnect();
    return false;
  }
  return true;
}

}  // namespace teleimpedance
