# rosserial_msgs/TopicInfo, written from the published field list (the project carries its own
# rosserial definitions because Debian packages no rosserial).
uint16 ID_PUBLISHER=0
uint16 ID_SUBSCRIBER=1
uint16 ID_SERVICE_SERVER=2
uint16 ID_SERVICE_CLIENT=4
uint16 ID_PARAMETER_REQUEST=6
uint16 ID_LOG=7
uint16 ID_TIME=10
uint16 ID_TX_STOP=11

uint16 topic_id       # endpoint id of the topic on the device
string topic_name
string message_type   # "pkg/Type"
string md5sum         # md5 of the message type (genmsg)
int32 buffer_size     # device buffer a message must fit in [bytes]
